//! Round trip with the built-in simulator (issue 4): simulate bannerman2011
//! with bead positions for 1 s, render the camera's view, track it, and
//! compare the box trajectory with the simulator's.

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_gdamp");

fn gdamp(args: &[&str]) {
    let out = Command::new(BIN).args(args).output().expect("run gdamp");
    assert!(
        out.status.success(),
        "gdamp {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read_csv(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn simulate_render_track_recovers_box_trajectory() {
    let tmp = tempfile::tempdir().unwrap();
    let (sim, frames, out) = (
        tmp.path().join("sim"),
        tmp.path().join("frames"),
        tmp.path().join("out"),
    );
    let p = |d: &Path| d.to_str().unwrap().to_string();
    gdamp(&[
        "simulate",
        "--preset",
        "bannerman2011",
        "--particles",
        "--duration-s",
        "1.0",
        "--out",
        &p(&sim),
    ]);
    gdamp(&["render", &p(&sim), "--out", &p(&frames), "--json"]);
    gdamp(&["track", &p(&frames), "--out", &p(&out), "--json"]);

    let cam = std::fs::read_to_string(frames.join("camera.toml")).unwrap();
    let cam: toml::Value = toml::from_str(&cam).unwrap();
    let scale = cam["scale_m_per_px"].as_float().unwrap();
    let sim_traj = read_csv(&sim.join("trajectory.csv"));
    let ts: Vec<f64> = sim_traj.iter().map(|r| r[0]).collect();
    let tracked = read_csv(&out.join("trajectory.csv"));
    let n_frames = std::fs::read_dir(&frames)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "png")
        })
        .count();
    assert!(
        tracked.len() * 100 >= n_frames * 95,
        "box and beads in only {} of {n_frames} frames",
        tracked.len()
    );
    let mut se = 0.0;
    for row in &tracked {
        // the simulator's box position at the frame time, linearly interpolated
        let k = ts.partition_point(|&t| t <= row[0]).clamp(1, ts.len() - 1);
        let f = (row[0] - ts[k - 1]) / (ts[k] - ts[k - 1]);
        let x = sim_traj[k - 1][1] + f * (sim_traj[k][1] - sim_traj[k - 1][1]);
        se += ((row[1] - x) / scale).powi(2);
    }
    let rms_px = (se / tracked.len() as f64).sqrt();
    eprintln!(
        "simulator round trip: {} frames, box_x RMS {rms_px:.4} px-equivalent ({:.2e} m)",
        tracked.len(),
        rms_px * scale
    );
    assert!(rms_px <= 0.1, "box RMS {rms_px} px");
}

/// Rows of `path` (a CSV with a header) as the columns `cols`, by name.
fn read_cols(path: &Path, cols: &[&str]) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let idx: Vec<usize> = cols
        .iter()
        .map(|c| head.iter().position(|h| h == c).unwrap())
        .collect();
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            idx.iter().map(|&i| v[i].parse().unwrap()).collect()
        })
        .collect()
}

/// Beads in a pile, seen through the box's walls and in front of and behind
/// each other (bannerman2011, 0.1 s, two arrangements): the tracker finds
/// the beads at least half visible, against the dark walls and the other
/// beads. The single-background fit with symmetric masks found 0.637 and
/// 0.633 of them; per-octant backgrounds and masks only by the beads in front
/// find 0.899 and 0.812 (measured), all detections true.
#[test]
fn beads_in_a_pile_are_found() {
    use gdamp::track::score::{score_circles, Circle};
    use std::collections::BTreeMap;
    let tmp = tempfile::tempdir().unwrap();
    let p = |d: &Path| d.to_str().unwrap().to_string();
    for seed in ["1", "5"] {
        let (sim, frames, out) = (
            tmp.path().join(format!("sim{seed}")),
            tmp.path().join(format!("frames{seed}")),
            tmp.path().join(format!("out{seed}")),
        );
        gdamp(&[
            "simulate",
            "--preset",
            "bannerman2011",
            "--particles",
            "--duration-s",
            "0.1",
            "--seed",
            seed,
            "--out",
            &p(&sim),
        ]);
        gdamp(&["render", &p(&sim), "--out", &p(&frames)]);
        gdamp(&["track", &p(&frames), "--out", &p(&out)]);
        let truth = read_cols(
            &frames.join("truth.csv"),
            &["frame", "x_px", "y_px", "r_px", "visible_fraction"],
        );
        let found = read_cols(
            &out.join("detections.csv"),
            &["frame", "x_px", "y_px", "r_px"],
        );
        let c = |r: &[f64]| Circle {
            x_px: r[1],
            y_px: r[2],
            r_px: r[3],
        };
        type Frame = (Vec<(Circle, f64)>, Vec<Circle>);
        let mut per: BTreeMap<i64, Frame> = BTreeMap::new();
        for r in &truth {
            per.entry(r[0] as i64).or_default().0.push((c(r), r[4]));
        }
        for r in &found {
            per.entry(r[0] as i64).or_default().1.push(c(r));
        }
        let (mut n_half, mut hit_half, mut n_full, mut hit_full) = (0, 0, 0, 0);
        let (mut n_found, mut n_true_match) = (0, 0);
        for (t, f) in per.values() {
            let sel = |lo: f64| -> Vec<Circle> {
                t.iter().filter(|(_, v)| *v >= lo).map(|p| p.0).collect()
            };
            let (half, full) = (sel(0.5), sel(0.9));
            n_half += half.len();
            hit_half += score_circles(f, &half, 0.5).n_matched;
            n_full += full.len();
            hit_full += score_circles(f, &full, 0.5).n_matched;
            n_found += f.len();
            n_true_match += score_circles(f, &sel(0.0), 0.5).n_matched;
        }
        let recall_half = hit_half as f64 / n_half as f64;
        let recall_full = hit_full as f64 / n_full as f64;
        let precision = n_true_match as f64 / n_found as f64;
        eprintln!(
            "seed {seed}: recall {recall_half:.4} of {n_half} beads >= half visible, \
             {recall_full:.4} of {n_full} >= 0.9 visible, precision {precision:.4}"
        );
        assert!(n_half > 500, "{n_half}");
        assert!(recall_half >= 0.75, "seed {seed}: recall {recall_half}");
        assert!(recall_full >= 0.9, "seed {seed}: recall {recall_full}");
        assert!(precision >= 0.98, "seed {seed}: precision {precision}");
    }
}
