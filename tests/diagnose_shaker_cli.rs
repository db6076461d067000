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
