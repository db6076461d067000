//! `gdamp demo` end to end, shortened: a 5 s free decay with viscous damping
//! planted, and a three-amplitude shaker scan. Every stage must write its
//! files, the tracked box must follow the simulator's to a fraction of a
//! pixel, and diagnose must name the planted effect and recover its size.

use gdamp::demo::{run_demo, DemoOptions};
use gdamp::diagnose::catalogue::Effect;

#[test]
fn demo_runs_every_stage_and_names_the_planted_effect() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let opts = DemoOptions {
        out_dir: out.clone(),
        effect: Some(Effect::ViscousDamping),
        seed: 3,
        duration_s: 5.0,
        scan_amplitudes_m: vec![0.01, 0.03, 0.05],
        ..Default::default()
    };
    let r = run_demo(&opts).unwrap();
    for line in &r.summary {
        eprintln!("{line}");
    }
    for f in [
        "sim/run.json",
        "sim/trajectory.csv",
        "sim/particles.csv",
        "frames/camera.toml",
        "frames/000000.png",
        "track/trajectory.csv",
        "box_track.png",
        "box_track_error.png",
        "friction.png",
        "diagnose/report.md",
        "scan/amplitude_scan.csv",
        "scan/amplitude_scan.png",
        "report.md",
    ] {
        let p = out.join(f);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 0, "{} missing or empty", p.display());
    }
    // 500 fps over 5 s, frames 0..=2500
    assert_eq!(r.render.frames, 2501);
    // every detection is a bead (hidden or not) within half a radius: none
    // on the box's walls, whose dark corners can look like a disc over a few
    // octants of its rim
    let truth = read_rows(
        &out.join("frames/truth.csv"),
        &["frame", "x_px", "y_px", "r_px"],
    );
    let found = read_rows(
        &out.join("track/detections.csv"),
        &["frame", "x_px", "y_px"],
    );
    let mut beads: std::collections::BTreeMap<i64, Vec<(f64, f64, f64)>> = Default::default();
    for t in &truth {
        beads
            .entry(t[0] as i64)
            .or_default()
            .push((t[1], t[2], t[3]));
    }
    let off = found
        .iter()
        .filter(|d| {
            beads.get(&(d[0] as i64)).is_none_or(|b| {
                b.iter()
                    .all(|&(x, y, r)| (x - d[1]).hypot(y - d[2]) > 0.5 * r)
            })
        })
        .count();
    assert!(found.len() > 10_000, "{} detections", found.len());
    assert_eq!(off, 0, "{off} of {} detections match no bead", found.len());
    assert_eq!(r.track.frames_with_box, r.track.frames);
    // the tracked box within 0.05 px (25 um) RMS of the simulator's
    assert!(
        r.track.box_rms_px < 0.05,
        "box RMS {} px",
        r.track.box_rms_px
    );
    // friction from the tracked record within 2 % of the same fit on the truth
    let (m, t) = (r.friction.mu_m_tot_n, r.friction.mu_m_tot_n_truth);
    assert!(
        (m - t).abs() <= 0.02 * t.abs(),
        "mu M_tot {m} N, truth {t} N"
    );
    // the diagnosis names the planted effect and recovers it within 2 stderr
    assert_eq!(r.diagnose.cause, "viscous-damping", "{:?}", r.diagnose);
    let c = &r.diagnose.params["damping_n_s_m"];
    assert!(
        (c.fitted - c.truth).abs() <= 2.0 * c.stderr,
        "damping {} +- {}, truth {}",
        c.fitted,
        c.stderr,
        c.truth
    );
    assert!(r.diagnose.gain_ratio.unwrap() <= 0.5);
    // the scan: three recordings, measured efficiency near the truth
    assert_eq!(r.scan.points.len(), 3);
    for p in &r.scan.points {
        let e = p.efficiency_measured.unwrap();
        assert!(
            (e - p.efficiency_truth).abs() < 0.05,
            "A = {} m: efficiency {e}, truth {}",
            p.amplitude_m,
            p.efficiency_truth
        );
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for link in [
        "box_track.png",
        "friction.png",
        "diagnose/report.md",
        "scan/amplitude_scan.png",
    ] {
        assert!(md.contains(link), "report.md does not link {link}");
    }
}

/// The rows of a CSV file as numbers, in the order of `cols`.
fn read_rows(path: &std::path::Path, cols: &[&str]) -> Vec<Vec<f64>> {
    let mut rd = csv::Reader::from_path(path).unwrap();
    let head = rd.headers().unwrap().clone();
    let idx: Vec<usize> = cols
        .iter()
        .map(|c| head.iter().position(|h| h == *c).unwrap())
        .collect();
    rd.records()
        .map(|r| {
            let r = r.unwrap();
            idx.iter().map(|&i| r[i].parse().unwrap()).collect()
        })
        .collect()
}
