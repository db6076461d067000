//! Linking detections frame to frame into tracks.
//!
//! Each live track predicts its next position from its last two (constant
//! velocity; position only after its first frame). Detections are assigned to
//! tracks by a minimum-cost one-to-one assignment (Hungarian) on the squared
//! distance to the prediction, within a gate of `max_step_px` (scaled up for
//! frames a track has missed). Solving the whole frame's assignment at once,
//! instead of greedy nearest neighbours, is what keeps two beads that pass
//! close from swapping identities. The optimum is found per connected
//! component of the gate graph (a track and a detection are joined when the
//! detection lies in the track's gate), which gives the same assignment as
//! one dense problem at a fraction of its O(n^3) cost. A track missing for more than
//! `max_gap_frames` frames ends; an unassigned detection starts a new track.
//! Track ids count from 0 in order of first appearance (ties in frame by
//! detection order), so the result is deterministic.

use super::hough::CellMap;
use super::hough::Detection;
use super::score::hungarian;

/// Options of [`Linker`] and [`link_tracks`].
#[derive(Debug, Clone, PartialEq)]
pub struct LinkOptions {
    /// Largest distance between a track's prediction and its detection (px).
    pub max_step_px: f64,
    /// How many frames in a row a track may go unseen before it ends.
    pub max_gap_frames: usize,
}

impl Default for LinkOptions {
    fn default() -> Self {
        LinkOptions {
            max_step_px: 10.0,
            max_gap_frames: 3,
        }
    }
}

/// One linked point: a detection with its track.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TrackPoint {
    /// Frame index.
    pub frame: usize,
    /// Track id.
    pub track_id: usize,
    /// Centre column coordinate (px).
    pub x_px: f64,
    /// Centre row coordinate (px).
    pub y_px: f64,
    /// Radius (px).
    pub r_px: f64,
}

#[derive(Debug, Clone)]
struct Live {
    id: usize,
    last_frame: usize,
    x: f64,
    y: f64,
    vx: f64,
    vy: f64,
    seen: usize,
}

/// One connected component of the gate graph: its tracks, its detections
/// (both ascending) and its gated edges (track, detection, squared distance).
type Component = (Vec<usize>, Vec<usize>, Vec<(usize, usize, f64)>);

/// Streaming linker: feed frames in order with [`Linker::push`].
#[derive(Debug, Clone)]
pub struct Linker {
    opts: LinkOptions,
    live: Vec<Live>,
    next_id: usize,
}

impl Linker {
    /// A linker with no tracks yet.
    pub fn new(opts: LinkOptions) -> Self {
        Linker {
            opts,
            live: Vec::new(),
            next_id: 0,
        }
    }

    /// Number of tracks started so far.
    pub fn tracks_started(&self) -> usize {
        self.next_id
    }

    /// Links the detections of `frame` (frames must come in increasing
    /// order); returns one point per detection, in detection order.
    ///
    /// The assignment is solved per connected component of the gate graph
    /// (tracks and detections joined where a detection lies within a track's
    /// gate): components are independent, so this is the optimum of the whole
    /// frame, at a cost of a few small Hungarian problems instead of one
    /// n x m one. Within a component a non-gated pair costs more than any
    /// set of gated pairs, so the most pairs possible are linked first, and
    /// that penalty is small enough to keep the distances exact.
    pub fn push(&mut self, frame: usize, dets: &[Detection]) -> Vec<TrackPoint> {
        self.expire(frame);
        let owner = self.assign_sparse(frame, dets);
        self.apply(frame, dets, &owner)
    }

    /// [`Linker::push`] with one dense Hungarian problem over all tracks and
    /// detections (the first implementation, with its non-gated penalty
    /// corrected; kept as the reference for tests and benchmarks).
    pub fn push_dense(&mut self, frame: usize, dets: &[Detection]) -> Vec<TrackPoint> {
        self.expire(frame);
        let owner = self.assign_dense(frame, dets);
        self.apply(frame, dets, &owner)
    }

    fn expire(&mut self, frame: usize) {
        let gap_limit = self.opts.max_gap_frames;
        self.live
            .retain(|t| frame > t.last_frame && frame - t.last_frame <= gap_limit + 1);
    }

    /// Prediction and gate radius (px) of live track `t` at `frame`.
    fn predict(&self, t: &Live, frame: usize) -> (f64, f64, f64) {
        let dt = (frame - t.last_frame) as f64;
        (
            t.x + t.vx * dt,
            t.y + t.vy * dt,
            self.opts.max_step_px * dt.sqrt(),
        )
    }

    fn assign_dense(&self, frame: usize, dets: &[Detection]) -> Vec<Option<usize>> {
        let (n, m) = (self.live.len(), dets.len());
        let mut cost = vec![f64::NAN; n * m];
        let mut maxc = 0.0f64;
        for (i, t) in self.live.iter().enumerate() {
            let (px, py, gate) = self.predict(t, frame);
            for (j, d) in dets.iter().enumerate() {
                let d2 = (d.x_px - px).powi(2) + (d.y_px - py).powi(2);
                if d2 <= gate * gate {
                    cost[i * m + j] = d2;
                    maxc = maxc.max(d2);
                }
            }
        }
        // A non-gated pair costs more than any min(n, m) gated pairs together.
        // (The first version used 1e18, which swamps the distances in the
        // Hungarian potentials as soon as one track has no gated detection,
        // and then returned assignments that were not the optimum.)
        let big = (n.min(m) as f64 + 1.0) * (maxc + 1.0);
        let gated: Vec<bool> = cost.iter().map(|c| !c.is_nan()).collect();
        for c in cost.iter_mut().filter(|c| c.is_nan()) {
            *c = big;
        }
        let assign = hungarian(&cost, n, m);
        let mut owner = vec![None; m];
        for (i, a) in assign.iter().enumerate() {
            if let Some(j) = *a {
                if gated[i * m + j] {
                    owner[j] = Some(i);
                }
            }
        }
        owner
    }

    fn assign_sparse(&self, frame: usize, dets: &[Detection]) -> Vec<Option<usize>> {
        let (n, m) = (self.live.len(), dets.len());
        let mut owner = vec![None; m];
        if n == 0 || m == 0 {
            return owner;
        }
        // detections bucketed in a grid of max_step_px cells
        let cell = self.opts.max_step_px.max(1e-6);
        let key = |x: f64, y: f64| ((x / cell).floor() as i64, (y / cell).floor() as i64);
        let mut grid: CellMap<(i64, i64), Vec<usize>> = CellMap::default();
        for (j, d) in dets.iter().enumerate() {
            grid.entry(key(d.x_px, d.y_px)).or_default().push(j);
        }
        // gated edges (track, detection, squared distance), tracks in order,
        // detections ascending
        let mut edges: Vec<(usize, usize, f64)> = Vec::new();
        let mut near: Vec<usize> = Vec::new();
        for (i, t) in self.live.iter().enumerate() {
            let (px, py, gate) = self.predict(t, frame);
            if !(px.is_finite() && py.is_finite()) {
                continue;
            }
            let reach = (gate / cell).ceil() as i64 + 1;
            let (kx, ky) = key(px, py);
            near.clear();
            for bx in kx - reach..=kx + reach {
                for by in ky - reach..=ky + reach {
                    if let Some(l) = grid.get(&(bx, by)) {
                        near.extend_from_slice(l);
                    }
                }
            }
            near.sort_unstable();
            for &j in &near {
                let d = &dets[j];
                let d2 = (d.x_px - px).powi(2) + (d.y_px - py).powi(2);
                if d2 <= gate * gate {
                    edges.push((i, j, d2));
                }
            }
        }
        // connected components: union-find over tracks 0..n and detections n..n+m
        let mut parent: Vec<usize> = (0..n + m).collect();
        fn find(p: &mut [usize], mut a: usize) -> usize {
            while p[a] != a {
                p[a] = p[p[a]];
                a = p[a];
            }
            a
        }
        for &(i, j, _) in &edges {
            let (a, b) = (find(&mut parent, i), find(&mut parent, n + j));
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
        let mut comp_of: CellMap<usize, usize> = CellMap::default();
        let mut comps: Vec<Component> = Vec::new();
        for &(i, j, c) in &edges {
            let root = find(&mut parent, i);
            let k = *comp_of.entry(root).or_insert_with(|| {
                comps.push((Vec::new(), Vec::new(), Vec::new()));
                comps.len() - 1
            });
            comps[k].2.push((i, j, c));
        }
        for (rows, cols, es) in &mut comps {
            rows.extend(es.iter().map(|e| e.0));
            rows.dedup(); // edges come track by track
            cols.extend(es.iter().map(|e| e.1));
            cols.sort_unstable();
            cols.dedup();
            if rows.len() == 1 && cols.len() == 1 {
                owner[cols[0]] = Some(rows[0]);
                continue;
            }
            let (cn, cm) = (rows.len(), cols.len());
            let maxc = es.iter().map(|e| e.2).fold(0.0f64, f64::max);
            // more than any cn gated pairs together: linking one more pair always pays
            let big = (cn.min(cm) as f64 + 1.0) * (maxc + 1.0);
            let mut cost = vec![big; cn * cm];
            let col_at = |j: usize| cols.binary_search(&j).expect("column of the component");
            let mut gated = vec![false; cn * cm];
            let mut ri = 0;
            for &(i, j, c) in es.iter() {
                while rows[ri] != i {
                    ri += 1;
                }
                let cj = col_at(j);
                cost[ri * cm + cj] = c;
                gated[ri * cm + cj] = true;
            }
            let assign = hungarian(&cost, cn, cm);
            for (ri, a) in assign.iter().enumerate() {
                if let Some(cj) = *a {
                    if gated[ri * cm + cj] {
                        owner[cols[cj]] = Some(rows[ri]);
                    }
                }
            }
        }
        owner
    }

    fn apply(
        &mut self,
        frame: usize,
        dets: &[Detection],
        owner: &[Option<usize>],
    ) -> Vec<TrackPoint> {
        let m = dets.len();
        let mut out = Vec::with_capacity(m);
        for (j, d) in dets.iter().enumerate() {
            let id = match owner[j] {
                Some(i) => {
                    let t = &mut self.live[i];
                    let dt = (frame - t.last_frame) as f64;
                    if t.seen >= 1 {
                        t.vx = (d.x_px - t.x) / dt;
                        t.vy = (d.y_px - t.y) / dt;
                    }
                    t.x = d.x_px;
                    t.y = d.y_px;
                    t.last_frame = frame;
                    t.seen += 1;
                    t.id
                }
                None => {
                    let id = self.next_id;
                    self.next_id += 1;
                    self.live.push(Live {
                        id,
                        last_frame: frame,
                        x: d.x_px,
                        y: d.y_px,
                        vx: 0.0,
                        vy: 0.0,
                        seen: 1,
                    });
                    id
                }
            };
            out.push(TrackPoint {
                frame,
                track_id: id,
                x_px: d.x_px,
                y_px: d.y_px,
                r_px: d.r_px,
            });
        }
        out
    }
}

/// Links a whole sequence: `frames[k]` holds the detections of frame k.
pub fn link_tracks(frames: &[Vec<Detection>], opts: &LinkOptions) -> Vec<TrackPoint> {
    let mut l = Linker::new(opts.clone());
    frames
        .iter()
        .enumerate()
        .flat_map(|(k, d)| l.push(k, d))
        .collect()
}

/// [`link_tracks`] through [`Linker::push_dense`] (one dense Hungarian
/// problem per frame): the first implementation, for tests and benchmarks.
pub fn link_tracks_dense(frames: &[Vec<Detection>], opts: &LinkOptions) -> Vec<TrackPoint> {
    let mut l = Linker::new(opts.clone());
    frames
        .iter()
        .enumerate()
        .flat_map(|(k, d)| l.push_dense(k, d))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::frames::Polarity;

    fn det(x: f64, y: f64) -> Detection {
        Detection {
            x_px: x,
            y_px: y,
            r_px: 5.0,
            score: 1.0,
            polarity: Polarity::Dark,
        }
    }

    #[test]
    fn close_passers_keep_identities_through_a_missing_frame() {
        // two beads on crossing straight lines, 6 px/frame, closest approach 3 px
        let mut frames = Vec::new();
        for k in 0..20 {
            let t = k as f64 - 10.0;
            let a = det(100.0 + 6.0 * t, 100.0 + 1.5);
            let b = det(100.0 - 6.0 * t, 100.0 - 1.5);
            // frame 9 loses bead a, frame 11 reports them in swapped order
            frames.push(match k {
                9 => vec![b],
                11 => vec![b, a],
                _ => vec![a, b],
            });
        }
        let pts = link_tracks(
            &frames,
            &LinkOptions {
                max_step_px: 8.0,
                max_gap_frames: 2,
            },
        );
        let ids_a: Vec<usize> = pts
            .iter()
            .filter(|p| p.y_px > 100.0)
            .map(|p| p.track_id)
            .collect();
        let ids_b: Vec<usize> = pts
            .iter()
            .filter(|p| p.y_px < 100.0)
            .map(|p| p.track_id)
            .collect();
        assert!(ids_a.iter().all(|&i| i == ids_a[0]), "{ids_a:?}");
        assert!(ids_b.iter().all(|&i| i == ids_b[0]), "{ids_b:?}");
        assert_ne!(ids_a[0], ids_b[0]);
    }

    #[test]
    fn long_gap_starts_a_new_track_and_far_jump_is_not_linked() {
        let frames = vec![
            vec![det(10.0, 10.0)],
            vec![],
            vec![],
            vec![],
            vec![],
            vec![det(10.0, 10.0)],
            vec![det(60.0, 10.0)],
        ];
        let pts = link_tracks(
            &frames,
            &LinkOptions {
                max_step_px: 5.0,
                max_gap_frames: 3,
            },
        );
        let ids: Vec<usize> = pts.iter().map(|p| p.track_id).collect();
        assert_eq!(ids, vec![0, 1, 2]);
    }
    /// Many beads moving and crossing, some missed, in shuffled order: the
    /// sparse linker gives the dense one's points exactly.
    #[test]
    fn sparse_linking_equals_dense() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..6 {
            let nb = [5, 20, 60, 120, 200, 40][case];
            let side = [60.0, 120.0, 200.0, 300.0, 300.0, 80.0][case];
            let mut pos: Vec<(f64, f64, f64, f64)> = (0..nb)
                .map(|_| {
                    (
                        rng.random_range(0.0..side),
                        rng.random_range(0.0..side),
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-3.0..3.0),
                    )
                })
                .collect();
            let mut frames = Vec::new();
            for _ in 0..40 {
                let mut f: Vec<Detection> = Vec::new();
                for p in &mut pos {
                    p.2 += rng.random_range(-0.5..0.5);
                    p.3 += rng.random_range(-0.5..0.5);
                    p.0 += p.2;
                    p.1 += p.3;
                    if rng.random_range(0.0..1.0) > 0.1 {
                        f.push(det(p.0, p.1));
                    }
                }
                // a few spurious detections
                for _ in 0..rng.random_range(0..4) {
                    f.push(det(
                        rng.random_range(0.0..side),
                        rng.random_range(0.0..side),
                    ));
                }
                // shuffle
                for k in (1..f.len()).rev() {
                    f.swap(k, rng.random_range(0..=k));
                }
                frames.push(f);
            }
            let o = LinkOptions {
                max_step_px: 6.0,
                max_gap_frames: 2,
            };
            let sparse = link_tracks(&frames, &o);
            let dense = link_tracks_dense(&frames, &o);
            if let Some(k) = (0..sparse.len()).find(|&k| sparse[k] != dense[k]) {
                // replay to the frame that differs and compare the two assignments
                let f = sparse[k].frame;
                let mut l = Linker::new(o.clone());
                for (q, d) in frames.iter().enumerate().take(f) {
                    l.push(q, d);
                }
                l.expire(f);
                let a = l.assign_sparse(f, &frames[f]);
                let b = l.assign_dense(f, &frames[f]);
                let tot = |ow: &[Option<usize>]| {
                    let mut s = (0usize, 0.0f64);
                    for (j, x) in ow.iter().enumerate() {
                        if let Some(i) = *x {
                            let (px, py, _) = l.predict(&l.live[i], f);
                            s.0 += 1;
                            s.1 +=
                                (frames[f][j].x_px - px).powi(2) + (frames[f][j].y_px - py).powi(2);
                        }
                    }
                    s
                };
                panic!(
                    "case {case} frame {f}: sparse {:?} dense {:?}",
                    tot(&a),
                    tot(&b)
                );
            }
        }
    }

    /// One frame's sparse assignment is optimal: it links as many gated pairs
    /// as possible and, among those, minimises the summed squared distance
    /// (brute force over all one-to-one assignments of small random frames).
    #[test]
    fn sparse_assignment_is_optimal_brute_force() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let o = LinkOptions {
            max_step_px: 4.0,
            max_gap_frames: 1,
        };
        for _ in 0..300 {
            let n = rng.random_range(1..6);
            let m = rng.random_range(1..6);
            let mut l = Linker::new(o.clone());
            let prev: Vec<Detection> = (0..n)
                .map(|_| det(rng.random_range(0.0..12.0), rng.random_range(0.0..12.0)))
                .collect();
            l.push(0, &prev);
            let cur: Vec<Detection> = (0..m)
                .map(|_| det(rng.random_range(0.0..12.0), rng.random_range(0.0..12.0)))
                .collect();
            let owner = l.assign_sparse(1, &cur);
            let c = |i: usize, j: usize| {
                (prev[i].x_px - cur[j].x_px).powi(2) + (prev[i].y_px - cur[j].y_px).powi(2)
            };
            let g2 = o.max_step_px * o.max_step_px;
            let mut used = vec![false; n];
            let mut got = (0usize, 0.0f64);
            for (j, a) in owner.iter().enumerate() {
                if let Some(i) = *a {
                    assert!(!used[i] && c(i, j) <= g2);
                    used[i] = true;
                    got = (got.0 + 1, got.1 + c(i, j));
                }
            }
            // brute force: each detection takes a free track or none
            fn best(
                j: usize,
                m: usize,
                used: &mut Vec<bool>,
                c: &dyn Fn(usize, usize) -> f64,
                g2: f64,
            ) -> (usize, f64) {
                if j == m {
                    return (0, 0.0);
                }
                let mut b = best(j + 1, m, used, c, g2);
                for i in 0..used.len() {
                    if !used[i] && c(i, j) <= g2 {
                        used[i] = true;
                        let r = best(j + 1, m, used, c, g2);
                        used[i] = false;
                        let r = (r.0 + 1, r.1 + c(i, j));
                        if r.0 > b.0 || (r.0 == b.0 && r.1 < b.1) {
                            b = r;
                        }
                    }
                }
                b
            }
            let want = best(0, m, &mut vec![false; n], &c, g2);
            assert_eq!(got.0, want.0);
            assert!((got.1 - want.1).abs() < 1e-9, "{got:?} {want:?}");
        }
    }
}
