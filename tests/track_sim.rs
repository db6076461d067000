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
