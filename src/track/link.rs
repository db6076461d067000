//! Linking detections frame to frame into tracks.
//!
//! Each live track predicts its next position from its last two (constant
//! velocity; position only after its first frame). Detections are assigned to
//! tracks by a minimum-cost one-to-one assignment (Hungarian) on the squared
//! distance to the prediction, within a gate of `max_step_px` (scaled up for
//! frames a track has missed). Solving the whole frame's assignment at once,
//! instead of greedy nearest neighbours, is what keeps two beads that pass
//! close from swapping identities. A track missing for more than
//! `max_gap_frames` frames ends; an unassigned detection starts a new track.
//! Track ids count from 0 in order of first appearance (ties in frame by
//! detection order), so the result is deterministic.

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
    pub fn push(&mut self, frame: usize, dets: &[Detection]) -> Vec<TrackPoint> {
        let gap_limit = self.opts.max_gap_frames;
        self.live
            .retain(|t| frame > t.last_frame && frame - t.last_frame <= gap_limit + 1);
        let (n, m) = (self.live.len(), dets.len());
        let big = 1e18;
        let mut cost = vec![big; n * m];
        for (i, t) in self.live.iter().enumerate() {
            let dt = (frame - t.last_frame) as f64;
            let (px, py) = (t.x + t.vx * dt, t.y + t.vy * dt);
            let gate = self.opts.max_step_px * dt.sqrt();
            for (j, d) in dets.iter().enumerate() {
                let d2 = (d.x_px - px).powi(2) + (d.y_px - py).powi(2);
                if d2 <= gate * gate {
                    cost[i * m + j] = d2;
                }
            }
        }
        let assign = hungarian(&cost, n, m);
        let mut owner = vec![None; m];
        for (i, a) in assign.iter().enumerate() {
            if let Some(j) = *a {
                if cost[i * m + j] < big {
                    owner[j] = Some(i);
                }
            }
        }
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
}
