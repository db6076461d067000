//! The event loop: beads in free flight (parabolic under gravity), the box in
//! closed-form (or Taylor-series) motion, and a calendar of the next collisions.
//! End-wall searches use a bound on the box's acceleration over the search's
//! span, from its start to at most one horizon (period / 8) later, so a bound
//! that holds only for a while (the moving anchor's) stays valid.
//!
//! Calendar: every bead owns one *pair-or-side-wall* event in a binary heap,
//! validated lazily by per-bead version counters (a bead's version changes
//! whenever its velocity does), and one *end-wall* prediction in a flat array,
//! which is recomputed for every bead whenever the box's motion changes (each
//! bead-end-wall collision kicks the box). An end-wall prediction is either a
//! contact time or a guaranteed lower bound ("not before"), at which the search
//! resumes; no contact is ever missed.

use super::cells::{Grid, MinTree};
use super::motion::{BoxMotion, BoxState};
use super::roots::{conservative_step, earliest_wall_root_from, pair_time, rising_root, WallHit};

/// Below this normal approach speed a contact is resting, not colliding (m/s).
pub const ZENO_BELOW_M_S: f64 = 1e-6;
/// The separation speed a resting contact is given (m/s).
pub const ZENO_SEPARATION_M_S: f64 = 1e-3;

/// Steps of the end-wall search for a bead whose own motion changed.
const FULL_STEPS: usize = 8;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Fixed physical parameters of a run.
#[derive(Debug, Clone)]
pub struct Params {
    /// Mass of one bead (kg).
    pub bead_mass_kg: f64,
    /// Bead diameter sigma (m).
    pub diameter_m: f64,
    /// Inner half-sizes of the box (x, y, z), m.
    pub half_m: [f64; 3],
    /// Bead-bead normal restitution.
    pub e_pp: f64,
    /// Bead-wall normal restitution.
    pub e_pw: f64,
    /// Collisions with a normal approach speed below this are elastic (m/s).
    pub elastic_below_m_s: f64,
    /// Viscoelastic restitution: when set, e_pp and e_pw hold at this impact
    /// speed and e(w) = 1 - (1 - e) (w / v_ref)^(1/5) elsewhere (m/s).
    pub viscoelastic_v_ref_m_s: Option<f64>,
    /// Constant gravity on the beads (m/s^2).
    pub gravity_m_s2: [f64; 3],
    /// Tangential restitution beta in [-1, 1] for bead-bead and bead-end-wall
    /// contacts: the tangential contact velocity becomes -beta times itself.
    /// -1: smooth spheres (no friction, no spin); +1: perfectly rough.
    pub beta: f64,
}

/// Cumulative collision losses by class (J), as in seed 000 Fig. 7.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Losses {
    /// Bead-bead collisions.
    pub pp_j: f64,
    /// Collisions with the two end walls.
    pub end_walls_j: f64,
    /// Collisions with the side walls.
    pub side_walls_j: f64,
}

impl Losses {
    /// All classes together (J).
    pub fn total_j(&self) -> f64 {
        self.pp_j + self.end_walls_j + self.side_walls_j
    }
}

#[derive(Debug, Clone, Copy)]
struct Bead {
    r: [f64; 3],
    v: [f64; 3],
    /// Angular velocity (rad/s); changes only in rough collisions.
    w: [f64; 3],
    t: f64,
    ver: u32,
}

/// Moment of inertia of a solid sphere, I = Q m R^2.
pub const INERTIA_Q: f64 = 0.4;

#[inline]
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

const SIDE_WALL: u32 = u32::MAX - 16;
/// Cell transits: TRANSIT + axis * 2 + (1 if towards +); `ver_partner` holds the cell.
const TRANSIT: u32 = SIDE_WALL + 4;

/// Above this many beads, pair searches use a cell grid.
pub const CELLS_ABOVE: usize = 48;

#[derive(Debug, Clone, Copy)]
struct Ev {
    t: f64,
    owner: u32,
    /// A bead index, or SIDE_WALL + (axis - 1) * 2 + (1 if the + wall).
    partner: u32,
    ver_owner: u32,
    ver_partner: u32,
}

impl PartialEq for Ev {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Ev {}
impl PartialOrd for Ev {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Ev {
    // Reversed: BinaryHeap is a max-heap, we want the earliest event; ties
    // broken by indices so the order is deterministic.
    fn cmp(&self, o: &Self) -> Ordering {
        o.t.total_cmp(&self.t)
            .then_with(|| o.owner.cmp(&self.owner))
            .then_with(|| o.partner.cmp(&self.partner))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum EndKind {
    Plus,
    Minus,
    Recheck,
}

/// Counts of processed events by kind.
#[derive(Debug, Clone, Copy, Default)]
pub struct EventCounts {
    /// Bead-bead collisions.
    pub pair: u64,
    /// Bead collisions with the side walls.
    pub side_wall: u64,
    /// Bead collisions with the end walls.
    pub end_wall: u64,
    /// Bookkeeping steps of the end-wall search (no collision).
    pub recheck: u64,
    /// Cell-grid transits (bookkeeping).
    pub transit: u64,
}

impl EventCounts {
    /// Collisions (rechecks are bookkeeping, not collisions).
    pub fn collisions(&self) -> u64 {
        self.pair + self.side_wall + self.end_wall
    }
}

/// The simulation state.
pub struct Engine {
    p: Params,
    beads: Vec<Bead>,
    pub(crate) motion: BoxMotion,
    heap: BinaryHeap<Ev>,
    /// The beads' reference positions, velocities and times as separate
    /// arrays (a copy of `beads`, kept in step by `sync`), so that the
    /// all-pairs search vectorises.
    soa: Soa,
    /// Scratch: candidate pair times of the all-pairs search.
    scratch: Vec<f64>,
    end_t: MinTree,
    end_kind: Vec<EndKind>,
    horizon_s: f64,
    /// Current time (s).
    pub t_s: f64,
    /// Events processed so far.
    pub counts: EventCounts,
    /// Collision losses so far.
    pub losses: Losses,
    /// Impulse delivered to the beads by the end walls along x, per output
    /// bin (N s): bin k collects contacts in [(k - 1/2) dt, (k + 1/2) dt).
    pub wall_impulse_bins: Vec<f64>,
    bin_dt_s: f64,
    bin_t0_s: f64,
    grid: Option<Grid>,
    /// Work done by the end walls on the beads, sum of J V_wall (J).
    pub wall_work_j: f64,
}

/// Bead references as structure of arrays.
#[derive(Debug, Clone, Default)]
struct Soa {
    r: [Vec<f64>; 3],
    v: [Vec<f64>; 3],
    t: Vec<f64>,
}

/// The state of one bead at some time.
#[derive(Debug, Clone, Copy)]
pub struct BeadState {
    /// Centre (m), lab frame.
    pub r_m: [f64; 3],
    /// Velocity (m/s).
    pub v_m_s: [f64; 3],
    /// Angular velocity (rad/s); zero for smooth spheres.
    pub w_rad_s: [f64; 3],
}

impl Engine {
    /// Sets up beads at `positions` (lab frame) at rest, at t = 0.
    /// `bins` impulse bins of width `bin_dt_s` are centred on
    /// `bin_t0_s + k bin_dt_s` (none when `bins` is 0).
    pub fn new(
        p: Params,
        positions: &[[f64; 3]],
        motion: BoxMotion,
        bins: usize,
        bin_dt_s: f64,
        bin_t0_s: f64,
    ) -> Self {
        let beads = positions
            .iter()
            .map(|&r| Bead {
                r,
                v: [0.0; 3],
                w: [0.0; 3],
                t: 0.0,
                ver: 0,
            })
            .collect::<Vec<_>>();
        let n = beads.len();
        let horizon_s = motion.period_s() / 8.0;
        let grid = (n > CELLS_ABOVE).then(|| {
            // The box's reach: its amplitude now plus half its length; beads
            // beyond stay in the edge cells, which is still correct.
            let st = motion.at(0.0);
            let reach = motion.accel_bound_over(0.0, horizon_s)
                / (2.0 * std::f64::consts::PI / motion.period_s()).powi(2)
                + st.x_m.abs()
                + p.half_m[0];
            Grid::new(
                [-reach, -p.half_m[1], -p.half_m[2]],
                [reach, p.half_m[1], p.half_m[2]],
                p.diameter_m * (1.0 + 1e-9),
                positions,
            )
        });
        let mut e = Engine {
            p,
            beads,
            motion,
            heap: BinaryHeap::with_capacity(4 * n + 16),
            soa: Soa {
                r: std::array::from_fn(|a| positions.iter().map(|p| p[a]).collect()),
                v: std::array::from_fn(|_| vec![0.0; n]),
                t: vec![0.0; n],
            },
            scratch: vec![f64::INFINITY; n],
            end_t: MinTree::new(n),
            end_kind: vec![EndKind::Recheck; n],
            horizon_s,
            t_s: 0.0,
            counts: EventCounts::default(),
            losses: Losses::default(),
            wall_impulse_bins: vec![0.0; bins],
            bin_dt_s,
            bin_t0_s,
            grid,
            wall_work_j: 0.0,
        };
        for i in 0..n {
            e.predict_pair_side(i);
            e.predict_end(i);
        }
        e
    }

    /// Number of beads.
    pub fn n(&self) -> usize {
        self.beads.len()
    }

    /// Bead `i` extrapolated to time `t` (no state change).
    #[inline]
    pub fn bead_at(&self, i: usize, t: f64) -> BeadState {
        let b = &self.beads[i];
        let dt = t - b.t;
        let g = self.p.gravity_m_s2;
        let mut r = [0.0; 3];
        let mut v = [0.0; 3];
        for a in 0..3 {
            r[a] = b.r[a] + dt * (b.v[a] + 0.5 * g[a] * dt);
            v[a] = b.v[a] + g[a] * dt;
        }
        BeadState {
            r_m: r,
            v_m_s: v,
            w_rad_s: b.w,
        }
    }

    /// Moves bead `i`'s reference to time `t`.
    #[inline]
    fn advance(&mut self, i: usize, t: f64) {
        let s = self.bead_at(i, t);
        let b = &mut self.beads[i];
        b.r = s.r_m;
        b.v = s.v_m_s;
        b.t = t;
        self.sync(i);
    }

    /// After a kick, one step of the end-wall search for every bead (what
    /// `predict_end_from` does with one step, over the arrays of the pair
    /// search): contact now, or a lower bound.
    /// The tree's inner nodes are left for the caller to rebuild.
    fn kick_repredict(&mut self, t0: f64, bs: BoxState) {
        let n = self.beads.len();
        let h = self.p.half_m[0] - 0.5 * self.p.diameter_m;
        let gx = self.p.gravity_m_s2[0];
        let t_max = t0 + self.horizon_s;
        let a_max = self.motion.accel_bound_over(t0, t_max);
        let (cp, cm) = ((gx + a_max).max(0.0), (-gx + a_max).max(0.0));
        let min_step = 1e-12 * (1.0 + t0.abs());
        let (rx, vx, tt) = (&self.soa.r[0][..n], &self.soa.v[0][..n], &self.soa.t[..n]);
        let out = &mut self.scratch[..n];
        for k in 0..n {
            let dt = t0 - tt[k];
            let d = rx[k] + dt * (vx[k] + 0.5 * gx * dt) - bs.x_m;
            let w = vx[k] + gx * dt - bs.v_m_s;
            let sp = conservative_step(d - h, w, cp, min_step);
            let sm = conservative_step(-d - h, -w, cm, min_step);
            // Encode: -1 contact on +, -2 contact on -, else the step.
            out[k] = if sp == 0.0 {
                -1.0
            } else if sm == 0.0 {
                -2.0
            } else {
                sp.min(sm)
            };
        }
        for k in 0..n {
            let s = self.scratch[k];
            let (t, kind) = if s == -1.0 {
                (t0, EndKind::Plus)
            } else if s == -2.0 {
                (t0, EndKind::Minus)
            } else {
                ((t0 + s).min(t_max), EndKind::Recheck)
            };
            self.end_t.set_lazy(k, t);
            self.end_kind[k] = kind;
        }
    }

    /// Copies bead `i`'s reference into the arrays of the pair search.
    #[inline]
    fn sync(&mut self, i: usize) {
        let b = &self.beads[i];
        for a in 0..3 {
            self.soa.r[a][i] = b.r[a];
            self.soa.v[a][i] = b.v[a];
        }
        self.soa.t[i] = b.t;
    }

    /// Time of the next event, without processing it.
    pub fn next_event_time(&mut self) -> f64 {
        let t_heap = self.peek_valid().map(|e| e.t).unwrap_or(f64::INFINITY);
        let t_end = self.end_t.min().1;
        t_heap.min(t_end)
    }

    /// Pops stale heap entries until the top is valid; re-predicts owners
    /// whose partner changed.
    fn peek_valid(&mut self) -> Option<Ev> {
        while let Some(&ev) = self.heap.peek() {
            let owner = ev.owner as usize;
            if self.beads[owner].ver != ev.ver_owner {
                self.heap.pop();
                continue;
            }
            if ev.partner < SIDE_WALL && self.beads[ev.partner as usize].ver != ev.ver_partner {
                self.heap.pop();
                self.predict_pair_side(owner);
                continue;
            }
            if ev.partner >= TRANSIT
                && self.grid.as_ref().map(|g| g.cell_index(owner)) != Some(ev.ver_partner)
            {
                self.heap.pop();
                continue;
            }
            return Some(ev);
        }
        None
    }

    /// Processes the next event if it happens at or before `t_limit`;
    /// returns false (and does nothing) otherwise.
    pub fn step(&mut self, t_limit: f64) -> bool {
        let heap_ev = self.peek_valid();
        let t_heap = heap_ev.map(|e| e.t).unwrap_or(f64::INFINITY);
        let (i_end, t_end) = self.end_t.min();
        let t = t_heap.min(t_end);
        if t.is_nan() || t > t_limit {
            return false;
        }
        self.t_s = t;
        if t_end < t_heap {
            match self.end_kind[i_end] {
                EndKind::Recheck => {
                    self.counts.recheck += 1;
                    let bs = self.motion.at(t);
                    self.predict_end_from(i_end, t, bs, FULL_STEPS, true);
                }
                kind => self.end_wall_collision(i_end, kind == EndKind::Plus, t),
            }
        } else {
            let ev = heap_ev.expect("heap event exists");
            self.heap.pop();
            let i = ev.owner as usize;
            if ev.partner < SIDE_WALL {
                self.pair_collision(i, ev.partner as usize, t);
            } else if ev.partner >= TRANSIT {
                let code = ev.partner - TRANSIT;
                self.counts.transit += 1;
                if let Some(g) = &mut self.grid {
                    g.shift(i, (code / 2) as usize, if code % 2 == 1 { 1 } else { -1 });
                }
                self.predict_pair_side(i);
            } else {
                let code = ev.partner - SIDE_WALL;
                self.side_wall_collision(i, 1 + (code / 2) as usize, code % 2 == 1, t);
            }
        }
        true
    }

    /// The restitution of a collision at normal approach speed `w`; for a
    /// resting contact (w < [`ZENO_BELOW_M_S`]) the value that makes the
    /// contact separate at [`ZENO_SEPARATION_M_S`] (see the module docs).
    #[inline]
    fn restitution(&self, e: f64, w: f64) -> f64 {
        if w < ZENO_BELOW_M_S {
            return ZENO_SEPARATION_M_S / w;
        }
        if w < self.p.elastic_below_m_s {
            return 1.0;
        }
        match self.p.viscoelastic_v_ref_m_s {
            None => e,
            Some(v_ref) => (1.0 - (1.0 - e) * (w / v_ref).powf(0.2)).clamp(0.0, 1.0),
        }
    }

    fn pair_collision(&mut self, i: usize, j: usize, t: f64) {
        self.advance(i, t);
        self.advance(j, t);
        let (bi, bj) = (self.beads[i], self.beads[j]);
        let d = [bj.r[0] - bi.r[0], bj.r[1] - bi.r[1], bj.r[2] - bi.r[2]];
        let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let n = [d[0] / dist, d[1] / dist, d[2] / dist];
        let w =
            (bi.v[0] - bj.v[0]) * n[0] + (bi.v[1] - bj.v[1]) * n[1] + (bi.v[2] - bj.v[2]) * n[2];
        if w > 0.0 {
            let e = self.restitution(self.p.e_pp, w);
            // Equal masses: each bead's normal velocity changes by (1+e) w / 2.
            let dv = 0.5 * (1.0 + e) * w;
            for (a, na) in n.iter().enumerate() {
                self.beads[i].v[a] -= dv * na;
                self.beads[j].v[a] += dv * na;
            }
            self.losses.pp_j += 0.25 * self.p.bead_mass_kg * (1.0 - e * e) * w * w;
            if self.p.beta > -1.0 {
                self.rough_pair(i, j, n, bi, bj, w);
            }
        }
        self.beads[i].ver = self.beads[i].ver.wrapping_add(1);
        self.sync(i);
        self.beads[j].ver = self.beads[j].ver.wrapping_add(1);
        self.sync(i);
        self.sync(j);
        self.counts.pair += 1;
        for k in [i, j] {
            self.predict_pair_side(k);
            self.predict_end(k);
        }
    }

    /// The tangential part of a rough bead-bead collision (equal spheres of
    /// radius R, I = q m R^2): the contact points' relative tangential velocity
    /// u_t becomes -beta u_t through an impulse J_t = -(1+beta) q m u_t / (2(1+q))
    /// on bead i (and -J_t on j), which also spins both.
    fn rough_pair(&mut self, i: usize, j: usize, n: [f64; 3], bi: Bead, bj: Bead, w_n: f64) {
        let r = 0.5 * self.p.diameter_m;
        let q = INERTIA_Q;
        let m = self.p.bead_mass_kg;
        let spin = cross([bi.w[0] + bj.w[0], bi.w[1] + bj.w[1], bi.w[2] + bj.w[2]], n);
        let mut ut = [0.0; 3];
        for a in 0..3 {
            // u = v_i - v_j + R (w_i + w_j) x n; tangential part (normal part is w_n n).
            ut[a] = bi.v[a] - bj.v[a] + r * spin[a] - w_n * n[a];
        }
        let k = -(1.0 + self.p.beta) * q * m / (2.0 * (1.0 + q));
        let jt = [k * ut[0], k * ut[1], k * ut[2]];
        let torque = cross(n, jt);
        let dw = r / (q * m * r * r);
        for a in 0..3 {
            self.beads[i].v[a] += jt[a] / m;
            self.beads[j].v[a] -= jt[a] / m;
            self.beads[i].w[a] += dw * torque[a];
            self.beads[j].w[a] += dw * torque[a];
        }
        let ut2 = ut[0] * ut[0] + ut[1] * ut[1] + ut[2] * ut[2];
        let m_t = q * m / (2.0 * (1.0 + q));
        self.losses.pp_j += 0.5 * m_t * (1.0 - self.p.beta * self.p.beta) * ut2;
    }

    /// The tangential part of a rough bead-end-wall collision; `n` is the
    /// outward normal (towards the wall). The wall has no tangential velocity.
    fn rough_wall(&mut self, i: usize, n: [f64; 3]) {
        let r = 0.5 * self.p.diameter_m;
        let q = INERTIA_Q;
        let m = self.p.bead_mass_kg;
        let b = self.beads[i];
        let spin = cross(b.w, n);
        // Tangential velocity of the contact point: (v + R w x n) without its x part.
        let ut = [0.0, b.v[1] + r * spin[1], b.v[2] + r * spin[2]];
        let k = -(1.0 + self.p.beta) * q * m / (1.0 + q);
        let jt = [0.0, k * ut[1], k * ut[2]];
        let torque = cross(n, jt);
        let dw = r / (q * m * r * r);
        for a in 0..3 {
            self.beads[i].v[a] += jt[a] / m;
            self.beads[i].w[a] += dw * torque[a];
        }
        let m_t = q * m / (1.0 + q);
        self.losses.end_walls_j +=
            0.5 * m_t * (1.0 - self.p.beta * self.p.beta) * (ut[1] * ut[1] + ut[2] * ut[2]);
    }

    fn side_wall_collision(&mut self, i: usize, axis: usize, plus: bool, t: f64) {
        self.advance(i, t);
        let v = self.beads[i].v[axis];
        let w = if plus { v } else { -v };
        if w > 0.0 {
            let e = self.restitution(self.p.e_pw, w);
            self.beads[i].v[axis] = -e * v;
            self.losses.side_walls_j += 0.5 * self.p.bead_mass_kg * (1.0 - e * e) * w * w;
        }
        self.beads[i].ver = self.beads[i].ver.wrapping_add(1);
        self.sync(i);
        self.counts.side_wall += 1;
        self.predict_pair_side(i);
        self.predict_end(i);
    }

    fn end_wall_collision(&mut self, i: usize, plus: bool, t: f64) {
        self.advance(i, t);
        let bs = self.motion.at(t);
        let u = self.beads[i].v[0];
        let w = if plus { u - bs.v_m_s } else { bs.v_m_s - u };
        let m = self.p.bead_mass_kg;
        self.counts.end_wall += 1;
        if w <= 0.0 {
            self.predict_end_from(i, t, bs, FULL_STEPS, true);
            return;
        }
        let e = self.restitution(self.p.e_pw, w);
        // Reduced mass; an infinitely heavy (driven) box gives mu = m.
        let (mu, box_mass) = match self.motion.mass_kg() {
            Some(big_m) => (m * big_m / (m + big_m), Some(big_m)),
            None => (m, None),
        };
        let sign = if plus { -1.0 } else { 1.0 };
        let impulse = sign * (1.0 + e) * mu * w; // on the bead, along x
        self.beads[i].v[0] += impulse / m;
        if self.p.beta > -1.0 {
            self.rough_wall(i, [if plus { 1.0 } else { -1.0 }, 0.0, 0.0]);
        }
        self.beads[i].ver = self.beads[i].ver.wrapping_add(1);
        self.sync(i);
        self.losses.end_walls_j += 0.5 * mu * (1.0 - e * e) * w * w;
        self.wall_work_j += impulse * bs.v_m_s;
        if !self.wall_impulse_bins.is_empty() {
            let k = ((t - self.bin_t0_s) / self.bin_dt_s).round();
            if k >= 0.0 {
                if let Some(b) = self.wall_impulse_bins.get_mut(k as usize) {
                    *b += impulse;
                }
            }
        }
        self.predict_pair_side(i);
        match box_mass {
            Some(big_m) => {
                self.motion.kick(t, -impulse / big_m);
                let bs = self.motion.at(t);
                self.kick_repredict(t, bs);
                self.predict_end_from(i, t, bs, FULL_STEPS, false);
                self.end_t.rebuild();
            }
            None => {
                let bs = self.motion.at(t);
                self.predict_end_from(i, t, bs, FULL_STEPS, true)
            }
        }
    }

    /// Predicts bead `i`'s next pair or side-wall event from its own time.
    fn predict_pair_side(&mut self, i: usize) {
        let t0 = self.t_s;
        let bi = self.bead_at(i, t0);
        let sigma = self.p.diameter_m;
        let mut best = f64::INFINITY;
        let mut partner = u32::MAX;
        let g = self.p.gravity_m_s2;
        match &self.grid {
            Some(grid) => {
                let beads = &self.beads;
                grid.for_neighbours(i, |j: usize| {
                    if j == i {
                        return;
                    }
                    // Bead j at t0, relative to bead i (gravity moves both alike).
                    let b = &beads[j];
                    let dt = t0 - b.t;
                    let mut dr = [0.0; 3];
                    let mut dv = [0.0; 3];
                    for a in 0..3 {
                        let v = b.v[a] + g[a] * dt;
                        dr[a] = b.r[a] + dt * (b.v[a] + 0.5 * g[a] * dt) - bi.r_m[a];
                        dv[a] = v - bi.v_m_s[a];
                    }
                    if let Some(tau) = pair_time(dr, dv, sigma) {
                        if tau < best {
                            best = tau;
                            partner = j as u32;
                        }
                    }
                });
            }
            None => {
                if let Some((tau, j)) =
                    all_pairs(&self.soa, &mut self.scratch, i, t0, &bi, g, sigma)
                {
                    best = tau;
                    partner = j as u32;
                }
            }
        }
        if let Some(g) = &self.grid {
            if let Some((tau, axis, dir)) = g.transit(i, bi.r_m, bi.v_m_s, self.p.gravity_m_s2) {
                self.heap.push(Ev {
                    t: t0 + tau,
                    owner: i as u32,
                    partner: TRANSIT + axis as u32 * 2 + (dir > 0) as u32,
                    ver_owner: self.beads[i].ver,
                    ver_partner: g.cell_index(i),
                });
            }
        }
        let r = 0.5 * sigma;
        for axis in 1..3 {
            let lim = self.p.half_m[axis] - r;
            let g = self.p.gravity_m_s2[axis];
            let (y, v) = (bi.r_m[axis], bi.v_m_s[axis]);
            for (plus, c, vv, gg) in [(true, y - lim, v, g), (false, -y - lim, -v, -g)] {
                if let Some(tau) = rising_root(c, vv, gg) {
                    if tau < best {
                        best = tau;
                        partner = SIDE_WALL + ((axis as u32 - 1) * 2) + plus as u32;
                    }
                }
            }
        }
        if best.is_finite() {
            let ver_partner = if partner < SIDE_WALL {
                self.beads[partner as usize].ver
            } else {
                0
            };
            self.heap.push(Ev {
                t: t0 + best,
                owner: i as u32,
                partner,
                ver_owner: self.beads[i].ver,
                ver_partner,
            });
        }
    }

    fn predict_end(&mut self, i: usize) {
        let bs = self.motion.at(self.t_s);
        self.predict_end_from(i, self.t_s, bs, FULL_STEPS, true);
    }

    /// Predicts bead `i`'s next end-wall contact from time `t0`, where the box
    /// is in state `bs0`, taking at most `steps` steps of the search. The first
    /// step needs no trigonometry, so re-predicting every bead after a kick
    /// with one step is cheap; the search resumes at a recheck if needed.
    fn predict_end_from(&mut self, i: usize, t0: f64, bs0: BoxState, steps: usize, update: bool) {
        let h = self.p.half_m[0] - 0.5 * self.p.diameter_m;
        let gx = self.p.gravity_m_s2[0];
        let t_max = t0 + self.horizon_s;
        let a_max = self.motion.accel_bound_over(t0, t_max);
        let b = self.beads[i];
        let motion = &self.motion;
        let bead = |t: f64| {
            let dt = t - b.t;
            (b.r[0] + dt * (b.v[0] + 0.5 * gx * dt), b.v[0] + gx * dt)
        };
        let rel = |t: f64| {
            let (x, u) = bead(t);
            let bs = motion.at(t);
            (x - bs.x_m, u - bs.v_m_s)
        };
        let (x0, u0) = bead(t0);
        let (d0, w0) = (x0 - bs0.x_m, u0 - bs0.v_m_s);
        let plus = earliest_wall_root_from(
            |t| {
                let (d, w) = rel(t);
                (d - h, w)
            },
            (d0 - h, w0),
            t0,
            t_max,
            gx + a_max,
            steps,
        );
        let minus = earliest_wall_root_from(
            |t| {
                let (d, w) = rel(t);
                (-d - h, -w)
            },
            (-d0 - h, -w0),
            t0,
            t_max,
            -gx + a_max,
            steps,
        );
        let (t, kind) = match (plus, minus) {
            (WallHit::At(a), WallHit::At(b)) => {
                if a <= b {
                    (a, EndKind::Plus)
                } else {
                    (b, EndKind::Minus)
                }
            }
            (WallHit::At(a), WallHit::NotBefore(b)) => {
                if a <= b {
                    (a, EndKind::Plus)
                } else {
                    (b, EndKind::Recheck)
                }
            }
            (WallHit::NotBefore(a), WallHit::At(b)) => {
                if b <= a {
                    (b, EndKind::Minus)
                } else {
                    (a, EndKind::Recheck)
                }
            }
            (WallHit::NotBefore(a), WallHit::NotBefore(b)) => (a.min(b), EndKind::Recheck),
        };
        if update {
            self.end_t.set(i, t);
        } else {
            self.end_t.set_lazy(i, t);
        }
        self.end_kind[i] = kind;
    }

    /// Sum over beads of a function of each bead's state at time `t`.
    pub fn beads_at(&self, t: f64) -> impl Iterator<Item = BeadState> + '_ {
        (0..self.beads.len()).map(move |i| self.bead_at(i, t))
    }

    /// The fixed parameters.
    pub fn params(&self) -> &Params {
        &self.p
    }
}

/// The earliest contact of bead `i` (state `bi` at `t0`) with any other
/// bead: the same arithmetic as [`pair_time`], written without branches over
/// structure-of-arrays so that the compiler vectorises it. Returns (time
/// from `t0`, partner).
#[inline]
fn all_pairs(
    s: &Soa,
    tau: &mut [f64],
    i: usize,
    t0: f64,
    bi: &BeadState,
    g: [f64; 3],
    sigma: f64,
) -> Option<(f64, usize)> {
    let n = s.t.len();
    let (rx, ry, rz) = (&s.r[0][..n], &s.r[1][..n], &s.r[2][..n]);
    let (vx, vy, vz) = (&s.v[0][..n], &s.v[1][..n], &s.v[2][..n]);
    let tt = &s.t[..n];
    let tau = &mut tau[..n];
    let s2 = sigma * sigma;
    for j in 0..n {
        let dt = t0 - tt[j];
        let hx = 0.5 * g[0] * dt;
        let hy = 0.5 * g[1] * dt;
        let hz = 0.5 * g[2] * dt;
        let dx = rx[j] + dt * (vx[j] + hx) - bi.r_m[0];
        let dy = ry[j] + dt * (vy[j] + hy) - bi.r_m[1];
        let dz = rz[j] + dt * (vz[j] + hz) - bi.r_m[2];
        let ux = vx[j] + g[0] * dt - bi.v_m_s[0];
        let uy = vy[j] + g[1] * dt - bi.v_m_s[1];
        let uz = vz[j] + g[2] * dt - bi.v_m_s[2];
        let b = dx * ux + dy * uy + dz * uz;
        let a = ux * ux + uy * uy + uz * uz;
        let c = dx * dx + dy * dy + dz * dz - s2;
        let disc = b * b - a * c;
        let t = c / (-b + disc.max(0.0).sqrt());
        let t = if c <= 0.0 { 0.0 } else { t };
        tau[j] = if b < 0.0 && disc >= 0.0 {
            t
        } else {
            f64::INFINITY
        };
    }
    tau[i] = f64::INFINITY;
    let mut best: Option<(f64, usize)> = None;
    for (j, &t) in tau.iter().enumerate() {
        if t < best.map_or(f64::INFINITY, |b| b.0) {
            best = Some((t, j));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The vectorised all-pairs search against the plain per-pair quadratic.
    #[test]
    fn all_pairs_matches_pair_time() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..200 {
            let n = rng.random_range(2..60);
            let g = [
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                0.0,
            ];
            let sigma = 0.01;
            let mut soa = Soa {
                r: std::array::from_fn(|_| vec![0.0; n]),
                v: std::array::from_fn(|_| vec![0.0; n]),
                t: vec![0.0; n],
            };
            for j in 0..n {
                for a in 0..3 {
                    soa.r[a][j] = rng.random_range(-0.05..0.05);
                    soa.v[a][j] = rng.random_range(-1.0..1.0);
                }
                soa.t[j] = rng.random_range(0.0..0.01);
            }
            let (i, t0) = (rng.random_range(0..n), 0.01);
            let at = |j: usize| -> ([f64; 3], [f64; 3]) {
                let dt = t0 - soa.t[j];
                let r = std::array::from_fn(|a| soa.r[a][j] + dt * (soa.v[a][j] + 0.5 * g[a] * dt));
                let v = std::array::from_fn(|a| soa.v[a][j] + g[a] * dt);
                (r, v)
            };
            let (ri, vi) = at(i);
            let bi = BeadState {
                r_m: ri,
                v_m_s: vi,
                w_rad_s: [0.0; 3],
            };
            let mut brute: Option<(f64, usize)> = None;
            for j in (0..n).filter(|&j| j != i) {
                let (rj, vj) = at(j);
                let dr = std::array::from_fn(|a| rj[a] - ri[a]);
                let dv = std::array::from_fn(|a| vj[a] - vi[a]);
                if let Some(t) = pair_time(dr, dv, sigma) {
                    if brute.is_none_or(|b| t < b.0) {
                        brute = Some((t, j));
                    }
                }
            }
            let mut scratch = vec![0.0; n];
            let fast = all_pairs(&soa, &mut scratch, i, t0, &bi, g, sigma);
            match (fast, brute) {
                (None, None) => {}
                (Some(f), Some(b)) => {
                    assert_eq!(f.1, b.1, "case {case}: partner");
                    assert!(
                        (f.0 - b.0).abs() <= 1e-15 * (1.0 + b.0),
                        "case {case}: {} vs {}",
                        f.0,
                        b.0
                    );
                }
                other => panic!("case {case}: {other:?}"),
            }
        }
    }
}
