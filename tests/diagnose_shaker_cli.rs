//! `gdamp diagnose --force F.csv --accel A.csv`: bad input exits 2 with a
//! message naming the problem; a good run prints one JSON object with the
//! documented keys and writes the report.

use std::path::Path;
use std::process::Command;

fn gdamp(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_gdamp"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A short sack2013 experiment file (1 s transient, 12 periods) in `dir`,
/// optionally driven at another frequency, and a simulated recording of it.
fn setup(dir: &Path, record_hz: f64) -> std::path::PathBuf {
    let mut e = gdamp::config::preset("sack2013").unwrap();
    let d = e.drive.as_mut().unwrap();
    d.enclosure_mass_kg = 0.5;
    d.transient_s = 1.0;
    e.run.duration_s = 4.0;
    e.run.sample_hz = 10_000.0;
    let cfg = dir.join("exp.toml");
    std::fs::write(&cfg, toml::to_string(&e).unwrap()).unwrap();
    let mut r = e.clone();
    r.drive.as_mut().unwrap().freq_hz = record_hz;
    r.run.seed = 5;
    let run = gdamp::sim::simulate(&r, &Default::default()).unwrap();
    gdamp::sim::write_run(&run, &r, &dir.join("rec")).unwrap();
    cfg
}

#[test]
fn missing_file_exits_2_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("nope_force.csv");
    let a = dir.path().join("nope_accel.csv");
    let (code, out, err) = gdamp(&[
        "diagnose",
        "--force",
        f.to_str().unwrap(),
        "--accel",
        a.to_str().unwrap(),
        "--preset",
        "sack2013",
    ]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("nope_force.csv") && err.contains("no such file"),
        "{err}"
    );
    let (code, _, err) = gdamp(&[
        "diagnose",
        "--force",
        f.to_str().unwrap(),
        "--preset",
        "sack2013",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--accel"), "{err}");
}

#[test]
fn mismatched_experiment_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = setup(dir.path(), 6.0);
    let rec = dir.path().join("rec");
    let f = rec.join("force.csv");
    let a = rec.join("accel.csv");
    // Recorded at 6 Hz, the file says 4 Hz.
    let (code, out, err) = gdamp(&[
        "diagnose",
        "--force",
        f.to_str().unwrap(),
        "--accel",
        a.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("force.csv") && err.contains("4 Hz"), "{err}");
    // A free-decay experiment has no drive.
    let (code, _, err) = gdamp(&[
        "diagnose",
        "--force",
        f.to_str().unwrap(),
        "--accel",
        a.to_str().unwrap(),
        "--preset",
        "bannerman2011",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("[drive]"), "{err}");
}

#[test]
fn json_and_report_of_a_clean_recording() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = setup(dir.path(), 4.0);
    let rec = dir.path().join("rec");
    let report = dir.path().join("report");
    let (code, out, err) = gdamp(&[
        "diagnose",
        "--force",
        rec.join("force.csv").to_str().unwrap(),
        "--accel",
        rec.join("accel.csv").to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--ensemble",
        "4",
        "--json",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "baseline",
        "discrepancies",
        "candidates",
        "cause",
        "ambiguous_with",
        "would_resolve",
        "extended_model",
        "gain",
        "recordings",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {out}");
    }
    for c in v["candidates"].as_array().unwrap() {
        for key in ["name", "params", "stderr", "heldout_error", "delta_bic"] {
            assert!(c.get(key).is_some(), "candidate lacks {key}");
        }
    }
    for key in ["heldout_error_before", "heldout_error_after", "ratio"] {
        assert!(v["gain"].get(key).is_some());
    }
    let r = &v["recordings"][0];
    let truth = r["power_truth_w"].as_f64().unwrap();
    let corrected = r["power_corrected_w"].as_f64().unwrap();
    assert!(
        (corrected - truth).abs() < 0.02 * truth,
        "{corrected} vs {truth}"
    );
    assert!(report.join("report.md").is_file());
    assert!(report.join("harmonics.png").is_file());
    assert!(report.join("power.png").is_file());
}

/// `simulate --force-gain` and `--air-damping-n-s-m` reach the experiment:
/// with no beads and no noise the force is M a + c v read through the gain,
/// so it is exactly GAIN times the calibrated record plus c v.
#[test]
fn simulate_takes_force_gain_and_air_damping_flags() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, extra: &[&str]| -> Vec<(f64, f64)> {
        let out = dir.path().join(name);
        let mut args = vec![
            "simulate",
            "--preset",
            "sack2013",
            "--n-particles",
            "0",
            "--enclosure-mass-kg",
            "0.5",
            "--duration-s",
            "2.5",
            "--sample-hz",
            "2000",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let (code, o, err) = gdamp(&args);
        assert_eq!(code, 0, "{o}{err}");
        let text = std::fs::read_to_string(out.join("force.csv")).unwrap();
        text.lines()
            .skip(1)
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                (v[0], v[1])
            })
            .collect()
    };
    let base = run("base", &[]);
    let gained = run("gain", &["--force-gain", "1.05"]);
    assert_eq!(base.len(), gained.len());
    assert!(base.len() > 100);
    for (b, g) in base.iter().zip(&gained) {
        assert!(
            (g.1 - 1.05 * b.1).abs() < 1e-6 * (1.0 + b.1.abs()),
            "{b:?} {g:?}"
        );
    }
    // Air: c v with v = X w cos(w t) adds a quadrature part of amplitude c X w.
    let air = run("air", &["--air-damping-n-s-m", "0.8"]);
    let (x, w) = (0.03, 2.0 * std::f64::consts::PI * 4.0);
    let max_diff = base
        .iter()
        .zip(&air)
        .map(|(b, a)| (a.1 - b.1).abs())
        .fold(0.0, f64::max);
    assert!(
        (max_diff - 0.8 * x * w).abs() < 0.01 * 0.8 * x * w,
        "{max_diff}"
    );
}
