//! A uniform lab-frame cell grid for many beads.
//!
//! Cells are at least one bead diameter wide, so two beads can touch only if
//! they sit in neighbouring cells: a bead's pair predictions need only the 27
//! cells around it, refreshed whenever it crosses into another cell (a
//! "transit" event). Beads beyond the grid are kept in its edge cells, which
//! extend to infinity outwards, so the grid never has to be exact.

use super::roots::rising_root;

/// The grid and which bead is where.
#[derive(Debug, Clone)]
pub struct Grid {
    origin: [f64; 3],
    cell: [f64; 3],
    dims: [usize; 3],
    members: Vec<Vec<u32>>,
    cell_of: Vec<[usize; 3]>,
}

impl Grid {
    /// A grid over [lo, hi] with cells at least `min_cell_m` wide.
    pub fn new(lo: [f64; 3], hi: [f64; 3], min_cell_m: f64, positions: &[[f64; 3]]) -> Self {
        let mut dims = [1usize; 3];
        let mut cell = [0.0; 3];
        for a in 0..3 {
            let range = (hi[a] - lo[a]).max(min_cell_m);
            dims[a] = ((range / min_cell_m).floor() as usize).clamp(1, 1024);
            cell[a] = range / dims[a] as f64;
        }
        let mut g = Grid {
            origin: lo,
            cell,
            dims,
            members: vec![Vec::new(); dims[0] * dims[1] * dims[2]],
            cell_of: Vec::with_capacity(positions.len()),
        };
        for (i, r) in positions.iter().enumerate() {
            let mut c = [0usize; 3];
            for a in 0..3 {
                let k = ((r[a] - g.origin[a]) / g.cell[a]).floor();
                c[a] = (k.max(0.0) as usize).min(g.dims[a] - 1);
            }
            g.cell_of.push(c);
            let idx = g.index(c);
            g.members[idx].push(i as u32);
        }
        g
    }

    #[inline]
    fn index(&self, c: [usize; 3]) -> usize {
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    /// Linear index of bead `i`'s cell.
    #[inline]
    pub fn cell_index(&self, i: usize) -> u32 {
        self.index(self.cell_of[i]) as u32
    }

    /// Calls `f` for every bead in the 27 cells around bead `i` (including `i`).
    #[inline]
    pub fn for_neighbours(&self, i: usize, mut f: impl FnMut(usize)) {
        let c = self.cell_of[i];
        let range = |a: usize| c[a].saturating_sub(1)..=(c[a] + 1).min(self.dims[a] - 1);
        for x in range(0) {
            for y in range(1) {
                for z in range(2) {
                    for &j in &self.members[self.index([x, y, z])] {
                        f(j as usize);
                    }
                }
            }
        }
    }

    /// Earliest time bead `i` (at `r`, velocity `v`, acceleration `g`) leaves
    /// its cell: (time from now, axis, +1 or -1).
    #[inline]
    pub fn transit(
        &self,
        i: usize,
        r: [f64; 3],
        v: [f64; 3],
        g: [f64; 3],
    ) -> Option<(f64, usize, i32)> {
        let c = self.cell_of[i];
        let mut best: Option<(f64, usize, i32)> = None;
        for a in 0..3 {
            let lo = self.origin[a] + c[a] as f64 * self.cell[a];
            let hi = lo + self.cell[a];
            if c[a] + 1 < self.dims[a] {
                if let Some(t) = rising_root(r[a] - hi, v[a], g[a]) {
                    if best.is_none_or(|b| t < b.0) {
                        best = Some((t, a, 1));
                    }
                }
            }
            if c[a] > 0 {
                if let Some(t) = rising_root(lo - r[a], -v[a], -g[a]) {
                    if best.is_none_or(|b| t < b.0) {
                        best = Some((t, a, -1));
                    }
                }
            }
        }
        best
    }

    /// Moves bead `i` one cell along `axis` in direction `dir`.
    pub fn shift(&mut self, i: usize, axis: usize, dir: i32) {
        let old = self.cell_of[i];
        let mut new = old;
        new[axis] = (old[axis] as i64 + dir as i64).clamp(0, self.dims[axis] as i64 - 1) as usize;
        if new == old {
            return;
        }
        let oi = self.index(old);
        if let Some(pos) = self.members[oi].iter().position(|&j| j as usize == i) {
            self.members[oi].swap_remove(pos);
        }
        let ni = self.index(new);
        self.members[ni].push(i as u32);
        self.cell_of[i] = new;
    }
}

/// A tournament tree over per-bead times: O(log N) updates, O(1) minimum.
#[derive(Debug, Clone)]
pub struct MinTree {
    size: usize,
    /// Node k holds (time, bead) of the earliest leaf below it; leaves at size + i.
    nodes: Vec<(f64, u32)>,
}

impl MinTree {
    /// A tree of `n` leaves, all at +infinity.
    pub fn new(n: usize) -> Self {
        let size = n.next_power_of_two().max(1);
        MinTree {
            size,
            nodes: vec![(f64::INFINITY, u32::MAX); 2 * size],
        }
    }

    #[inline]
    fn better(a: (f64, u32), b: (f64, u32)) -> (f64, u32) {
        if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) {
            b
        } else {
            a
        }
    }

    /// Sets leaf `i` to `t` and updates its ancestors.
    #[inline]
    pub fn set(&mut self, i: usize, t: f64) {
        let mut k = self.size + i;
        self.nodes[k] = (t, i as u32);
        while k > 1 {
            k /= 2;
            self.nodes[k] = Self::better(self.nodes[2 * k], self.nodes[2 * k + 1]);
        }
    }

    /// Sets leaf `i` without updating ancestors; call [`rebuild`](Self::rebuild) after.
    #[inline]
    pub fn set_lazy(&mut self, i: usize, t: f64) {
        self.nodes[self.size + i] = (t, i as u32);
    }

    /// Recomputes every inner node.
    pub fn rebuild(&mut self) {
        for k in (1..self.size).rev() {
            self.nodes[k] = Self::better(self.nodes[2 * k], self.nodes[2 * k + 1]);
        }
    }

    /// The earliest (bead, time).
    #[inline]
    pub fn min(&self) -> (usize, f64) {
        let (t, i) = self.nodes[1];
        (i as usize, t)
    }
}
