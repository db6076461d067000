//! End to end through the binary: `gdamp render` a synthetic simulation run
//! (files of exactly the simulator's format), `gdamp track` the frames, and
//! compare with the truth; plus the bad-input cases of issue 4.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_gdamp");

/// A simulation-format run of bannerman2011: the box oscillates (decaying
/// cosine from +amplitude), 12 beads move with it on small circles, at
/// different depths, without overlapping. Sampled at 2 kHz for `dur_s`.
fn write_sim(dir: &Path, dur_s: f64) {
    let exp = gdamp::config::preset("bannerman2011").unwrap();
    let run = serde_json::json!({ "gdamp_version": "test", "experiment": exp, "seed": 1 });
    std::fs::write(dir.join("run.json"), serde_json::to_string(&run).unwrap()).unwrap();
    let (mut traj, mut parts) = (
        String::from("t_s,box_x_m,box_v_m_s,granulate_x_m,granulate_v_m_s\n"),
        String::from("t_s,id,x_m,y_m,z_m\n"),
    );
    let n = (dur_s * 2000.0).round() as usize;
    let w = 2.0 * std::f64::consts::PI * 1.06;
    for k in 0..=n {
        let t = k as f64 / 2000.0;
        let bx = 0.1075 * (-0.3 * t).exp() * (w * t).cos();
        let mut gx = 0.0;
        let mut ps = Vec::new();
        for i in 0..12 {
            let (col, row) = ((i % 3) as f64 - 1.0, (i / 3) as f64 - 1.5);
            let ph = 0.7 * i as f64;
            let x = bx + 0.0125 * col + 0.0008 * (20.0 * t + ph).cos();
            let y = 0.0115 * row + 0.0008 * (20.0 * t + ph).sin();
            let z = 0.01 * ((i * 7) % 5) as f64 - 0.02;
            gx += x / 12.0;
            ps.push((i, x, y, z));
        }
        writeln!(traj, "{t},{bx},0,{gx},0").unwrap();
        for (i, x, y, z) in ps {
            writeln!(parts, "{t},{i},{x},{y},{z}").unwrap();
        }
    }
    std::fs::write(dir.join("trajectory.csv"), traj).unwrap();
    std::fs::write(dir.join("particles.csv"), parts).unwrap();
}

fn gdamp(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().expect("run gdamp")
}

fn read_csv(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn render_then_track_recovers_box_and_beads() {
    let tmp = tempfile::tempdir().unwrap();
    let (sim, frames, out, out1) = (
        tmp.path().join("sim"),
        tmp.path().join("frames"),
        tmp.path().join("out"),
        tmp.path().join("out1"),
    );
    std::fs::create_dir(&sim).unwrap();
    write_sim(&sim, 0.1);
    let r = gdamp(&[
        "render",
        sim.to_str().unwrap(),
        "--out",
        frames.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(summary["frames"], 51);
    assert!(frames.join("camera.toml").exists() && frames.join("000050.png").exists());

    let r = gdamp(&[
        "track",
        frames.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    for key in [
        "frames",
        "frames_failed",
        "detections",
        "detections_outside_box",
        "tracks",
        "decode_s",
        "detect_s",
        "link_s",
        "write_s",
        "detect_mpx_per_s",
    ] {
        assert!(s.get(key).is_some(), "missing {key}");
    }
    assert_eq!(s["frames"], 51);
    assert_eq!(s["frames_failed"], 0);
    assert_eq!(s["tracks"], 12, "{s}");
    assert_eq!(s["detections"], 51 * 12);
    assert_eq!(s["detections_outside_box"], 0, "{s}");

    // box against box_truth.csv, in px
    let bt = read_csv(&frames.join("box_truth.csv"));
    let bf = read_csv(&out.join("box.csv"));
    assert_eq!(bf.len(), bt.len());
    let rms = (bf
        .iter()
        .zip(&bt)
        .map(|(f, t)| (f[1] - t[1]).powi(2))
        .sum::<f64>()
        / bf.len() as f64)
        .sqrt();
    eprintln!("box x RMS vs truth: {rms:.4} px");
    assert!(rms <= 0.05, "{rms}");
    // trajectory.csv against the simulator's box_x_m at the frame times
    let traj = read_csv(&out.join("trajectory.csv"));
    let sim_traj = read_csv(&sim.join("trajectory.csv"));
    let scale = 1.0 / 3000.0;
    let mut se = 0.0;
    for row in &traj {
        let k = (row[0] * 2000.0).round() as usize;
        se += ((row[1] - sim_traj[k][1]) / scale).powi(2);
        assert_eq!(row[3], 12.0);
    }
    let rms_px = (se / traj.len() as f64).sqrt();
    eprintln!("trajectory box_x RMS: {rms_px:.4} px-equivalent");
    assert!(rms_px <= 0.1, "{rms_px}");
    // every track follows one true bead
    let truth = read_csv(&frames.join("truth.csv"));
    let tracks = read_csv(&out.join("tracks.csv"));
    let mut owner = std::collections::HashMap::new();
    let mut se = 0.0;
    for p in &tracks {
        let t = truth
            .iter()
            .filter(|t| t[0] == p[0])
            .min_by(|a, b| {
                (a[2] - p[2])
                    .hypot(a[3] - p[3])
                    .total_cmp(&(b[2] - p[2]).hypot(b[3] - p[3]))
            })
            .unwrap();
        se += (t[2] - p[2]).powi(2) + (t[3] - p[3]).powi(2);
        let id = *owner.entry(p[1] as usize).or_insert(t[1] as usize);
        assert_eq!(id, t[1] as usize, "track {} switched beads", p[1]);
    }
    let bead_rms = (se / tracks.len() as f64).sqrt();
    eprintln!("bead centre RMS in tracks: {bead_rms:.4} px");
    assert!(bead_rms < 0.1);

    // one thread gives byte-identical files
    let r = gdamp(&[
        "track",
        frames.to_str().unwrap(),
        "--out",
        out1.to_str().unwrap(),
        "--threads",
        "1",
        "--json",
    ]);
    assert!(r.status.success());
    for f in ["detections.csv", "tracks.csv", "box.csv", "trajectory.csv"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(out1.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

fn write_test_frames(dir: &Path, n: usize, size: (usize, usize)) {
    use gdamp::render::frames::{render_frame, Disc, FrameOptions, Scene};
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..n {
        let s = Scene {
            width: size.0,
            height: size.1,
            discs: vec![
                Disc::new(30.0 + k as f64, 30.5, 10.0),
                Disc::new(70.0, 40.0 - k as f64, 10.0),
            ],
            outline: None,
        };
        let f = render_frame(&s, &FrameOptions::default(), k as u64).unwrap();
        gdamp::track::frames_io::write_png(&dir.join(format!("f{k}.png")), &f).unwrap();
    }
}

#[test]
fn empty_folder_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let r = gdamp(&[
        "track",
        tmp.path().to_str().unwrap(),
        "--out",
        tmp.path().join("o").to_str().unwrap(),
        "--fps",
        "100",
        "--scale-m-per-px",
        "0.001",
        "--radius-px",
        "10",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("no frames") && err.contains(tmp.path().to_str().unwrap()),
        "{err}"
    );
}

#[test]
fn missing_calibration_names_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    write_test_frames(tmp.path(), 2, (100, 60));
    let r = gdamp(&[
        "track",
        tmp.path().to_str().unwrap(),
        "--out",
        tmp.path().join("o").to_str().unwrap(),
        "--radius-px",
        "10",
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--fps"));
}

#[test]
fn truncated_and_mixed_size_frames_are_skipped_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("frames");
    write_test_frames(&d, 5, (100, 60));
    // truncate f2.png, make f3.png another size, add an unreadable garbage file
    let bytes = std::fs::read(d.join("f2.png")).unwrap();
    std::fs::write(d.join("f2.png"), &bytes[..bytes.len() / 2]).unwrap();
    write_test_frames(&tmp.path().join("big"), 4, (120, 60));
    std::fs::copy(tmp.path().join("big/f3.png"), d.join("f3.png")).unwrap();
    std::fs::write(d.join("f9.jpg"), b"not a jpeg").unwrap();
    let out = tmp.path().join("o");
    let r = gdamp(&[
        "track",
        d.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--fps",
        "100",
        "--scale-m-per-px",
        "0.001",
        "--radius-px",
        "10",
        "--no-box",
        "--json",
    ]);
    assert_eq!(
        r.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("f2.png") && err.contains("f3.png") && err.contains("f9.jpg"),
        "{err}"
    );
    assert!(
        err.contains("120x60") && err.contains("expected 100x60"),
        "{err}"
    );
    let s: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(s["frames"], 6);
    assert_eq!(s["frames_failed"], 3);
    assert_eq!(s["detections"], 6, "{s}"); // frames 0, 1, 4 with two discs each
    assert_eq!(s["tracks"], 2, "{s}");
}

#[test]
fn radius_larger_than_frame_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    write_test_frames(tmp.path(), 2, (100, 60));
    let r = gdamp(&[
        "track",
        tmp.path().to_str().unwrap(),
        "--out",
        tmp.path().join("o").to_str().unwrap(),
        "--fps",
        "100",
        "--scale-m-per-px",
        "0.001",
        "--radius-px",
        "80",
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("radius") && err.contains("100x60"), "{err}");
}

#[test]
fn folder_with_no_circles_succeeds_with_a_warning() {
    use gdamp::render::frames::{render_frame, FrameOptions, Scene};
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("frames");
    std::fs::create_dir(&d).unwrap();
    for k in 0..3 {
        let f = render_frame(
            &Scene {
                width: 90,
                height: 70,
                discs: vec![],
                outline: None,
            },
            &FrameOptions::default(),
            k,
        )
        .unwrap();
        gdamp::track::frames_io::write_png(&d.join(format!("{k}.png")), &f).unwrap();
    }
    let r = gdamp(&[
        "track",
        d.to_str().unwrap(),
        "--out",
        tmp.path().join("o").to_str().unwrap(),
        "--fps",
        "100",
        "--scale-m-per-px",
        "0.001",
        "--radius-px",
        "10",
        "--json",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let s: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(s["detections"], 0);
    assert!(String::from_utf8_lossy(&r.stderr).contains("no circles found"));
    assert_eq!(
        std::fs::read_to_string(tmp.path().join("o/detections.csv")).unwrap(),
        "frame,x_px,y_px,r_px,score\n"
    );
}

#[test]
fn render_without_particles_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    write_sim(tmp.path(), 0.01);
    std::fs::remove_file(tmp.path().join("particles.csv")).unwrap();
    let r = gdamp(&[
        "render",
        tmp.path().to_str().unwrap(),
        "--out",
        tmp.path().join("f").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("particles.csv") && err.contains("--particles"),
        "{err}"
    );
}
