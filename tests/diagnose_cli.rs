//! `gdamp diagnose` from the command line: bad input, the JSON interface,
//! the report, and the pipeline from video (render, track, diagnose).

use std::path::Path;
use std::process::Command;

fn gdamp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gdamp"))
}

/// Runs `cmd` and fails the test with its stderr unless it succeeds.
fn run_ok(cmd: &mut Command) {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn simulate(dir: &Path, extra: &[&str]) {
    run_ok(
        gdamp()
            .args([
                "simulate",
                "--preset",
                "bannerman2011",
                "--sample-hz",
                "500",
                "--out",
            ])
            .arg(dir)
            .args(extra),
    );
}

/// Runs diagnose and returns (exit code, stdout, stderr).
fn diagnose(args: &[&str]) -> (i32, String, String) {
    let out = gdamp().arg("diagnose").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_record_too_short_for_four_turning_points_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), &["--duration-s", "1.2"]);
    let traj = dir.path().join("trajectory.csv");
    let (code, _, err) = diagnose(&[traj.to_str().unwrap(), "--preset", "bannerman2011"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("turning points") && err.contains("at least 4"),
        "{err}"
    );
}

#[test]
fn a_config_that_does_not_match_the_data_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), &["--duration-s", "6"]);
    // The same record with its time axis doubled: the period is off by 2.
    let text = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    let mut out = String::from("t_s,box_x_m\n");
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[0].parse().unwrap();
        out.push_str(&format!("{},{}\n", 2.0 * t, f[1]));
    }
    let slow = dir.path().join("slow.csv");
    std::fs::write(&slow, out).unwrap();
    let (code, _, err) = diagnose(&[slow.to_str().unwrap(), "--preset", "bannerman2011"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("half period") && err.contains("does not"),
        "{err}"
    );
    // A release amplitude the config does not describe.
    let traj = dir.path().join("trajectory.csv");
    let (code, _, err) = diagnose(&[
        traj.to_str().unwrap(),
        "--preset",
        "bannerman2011",
        "--amplitude-m",
        "0.05",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("released from") && err.contains("amplitude"),
        "{err}"
    );
}

#[test]
fn a_missing_config_or_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), &["--duration-s", "3"]);
    let traj = dir.path().join("trajectory.csv");
    let (code, _, err) = diagnose(&[traj.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--config") && err.contains("--preset"),
        "{err}"
    );
    let (code, _, err) = diagnose(&[traj.to_str().unwrap(), "--config", "/nonexistent/x.toml"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/x.toml"), "{err}");
    let (code, _, err) = diagnose(&["/nonexistent/m.csv", "--preset", "bannerman2011"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/nonexistent/m.csv"), "{err}");
    let (code, _, err) = diagnose(&[
        traj.to_str().unwrap(),
        "--preset",
        "bannerman2011",
        "--candidates",
        "gremlins",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("gremlins") && err.contains("viscous-damping"),
        "{err}"
    );
}

/// The JSON keys of the issue, and the report with its plots, on a record
/// with a dashpot (two candidates only, to keep the test quick).
#[test]
fn json_and_report() {
    let dir = tempfile::tempdir().unwrap();
    simulate(
        dir.path(),
        &["--seed", "4321", "--spring-damping-n-s-m", "0.02"],
    );
    let traj = dir.path().join("trajectory.csv");
    let report = dir.path().join("report");
    let (code, out, err) = diagnose(&[
        traj.to_str().unwrap(),
        "--preset",
        "bannerman2011",
        "--candidates",
        "viscous-damping,timing-error",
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
        "extended_model",
        "gain",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {out}");
    }
    assert_eq!(v["cause"], "viscous-damping", "{out}");
    let c = &v["candidates"][0];
    for key in ["name", "params", "stderr", "heldout_error", "delta_bic"] {
        assert!(c.get(key).is_some(), "candidate lacks {key}: {c}");
    }
    let g = &v["gain"];
    for key in ["heldout_error_before", "heldout_error_after", "ratio"] {
        assert!(g[key].as_f64().is_some(), "gain lacks {key}: {g}");
    }
    let c_fit = v["extended_model"]["params"]["damping_n_s_m"]
        .as_f64()
        .unwrap();
    let c_se = v["extended_model"]["stderr"]["damping_n_s_m"]
        .as_f64()
        .unwrap();
    assert!((c_fit - 0.02).abs() <= 2.0 * c_se, "{c_fit} +- {c_se}");
    for f in [
        "report.md",
        "baseline.png",
        "extended.png",
        "candidates.png",
    ] {
        let p = report.join(f);
        assert!(
            p.metadata().map(|m| m.len() > 1000).unwrap_or(false),
            "{f} missing or empty"
        );
    }
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("viscous-damping") && md.contains("baseline.png"));
}

/// Render a run with a planted dashpot as camera frames, track them, and
/// diagnose the tracked trajectory: the same cause comes out.
#[test]
fn pipeline_from_video() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("sim");
    let frames = dir.path().join("frames");
    let track = dir.path().join("track");
    run_ok(
        gdamp()
            .args(["simulate", "--preset", "bannerman2011", "--seed", "4242"])
            .args([
                "--spring-damping-n-s-m",
                "0.03",
                "--particles",
                "--sample-hz",
                "100",
            ])
            .arg("--out")
            .arg(&sim),
    );
    run_ok(
        gdamp()
            .arg("render")
            .arg(&sim)
            .args(["--fps", "100", "--seed", "3", "--out"])
            .arg(&frames),
    );
    run_ok(gdamp().arg("track").arg(&frames).arg("--out").arg(&track));
    let traj = track.join("trajectory.csv");
    let (code, out, err) = diagnose(&[
        traj.to_str().unwrap(),
        "--preset",
        "bannerman2011",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["cause"], "viscous-damping", "{out}");
    let c = v["extended_model"]["params"]["damping_n_s_m"]
        .as_f64()
        .unwrap();
    let se = v["extended_model"]["stderr"]["damping_n_s_m"]
        .as_f64()
        .unwrap();
    eprintln!("from video: c = {c} +- {se} (truth 0.03)");
    assert!((c - 0.03).abs() <= 2.0 * se, "{c} +- {se}");
    assert!(v["gain"]["ratio"].as_f64().unwrap() <= 0.5, "{out}");
}
