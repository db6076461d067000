//! `gdamp fit-friction` through the binary: output keys, plots, and bad input.

use gdamp::friction::models::{eval_decay, DecayParams};
use std::path::{Path, PathBuf};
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

/// Writes a CSV with the given header and rows.
fn write_csv(dir: &Path, name: &str, header: &str, rows: impl Iterator<Item = String>) -> PathBuf {
    let path = dir.join(name);
    let mut text = format!("{header}\n");
    for r in rows {
        text.push_str(&r);
        text.push('\n');
    }
    std::fs::write(&path, text).unwrap();
    path
}

fn coulomb(d: f64, duration: f64, fps: f64) -> (Vec<f64>, Vec<f64>) {
    let p = DecayParams {
        friction_m: d,
        damping_ratio: 0.0,
        omega_rad_s: 6.67,
        t_release_s: 0.25,
        offset_m: 0.0,
        delta0_m: 0.1075,
    };
    let t: Vec<f64> = (0..(duration * fps) as usize)
        .map(|i| i as f64 / fps)
        .collect();
    let mut x = vec![0.0; t.len()];
    eval_decay(&p, &t, &mut x);
    // Deterministic small "noise" so the fits see a realistic residual.
    for (i, v) in x.iter_mut().enumerate() {
        *v += 1e-4 * ((i as f64 * 12.9898).sin() * 43758.5453).fract();
    }
    (t, x)
}

fn trajectory_csv(dir: &Path, name: &str, t: &[f64], x: &[f64]) -> PathBuf {
    write_csv(
        dir,
        name,
        "t_s,box_x_m,box_v_m_s,granulate_x_m,granulate_v_m_s",
        t.iter().zip(x).map(|(t, x)| format!("{t},{x},0,0,0")),
    )
}

#[test]
fn json_has_the_documented_keys_and_the_plot_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let (t, x) = coulomb(0.004, 6.0, 500.0);
    let csv = trajectory_csv(dir.path(), "trajectory.csv", &t, &x);
    let png = dir.path().join("fit.png");
    let (code, out, err) = gdamp(&[
        "fit-friction",
        csv.to_str().unwrap(),
        "--preset",
        "bannerman2011",
        "--json",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "delta0_m",
        "peak_index",
        "mu_m_tot_n",
        "mu_m_s2",
        "per_peak",
        "models",
        "best_model",
        "valid_until_s",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {out}");
    }
    let k = 0.434 * (2.0 * std::f64::consts::PI * 1.23f64).powi(2);
    let mu = v["mu_m_tot_n"].as_f64().unwrap();
    assert!((mu / (k * 0.004) - 1.0).abs() < 0.01, "mu M_tot {mu}");
    assert!((v["mu_m_s2"].as_f64().unwrap() - mu / 0.58348).abs() < 1e-3);
    assert_eq!(v["peak_index"], 3);
    assert_eq!(v["best_model"], "coulomb");
    let pp = &v["per_peak"][0];
    for key in ["n", "t_s", "x_m", "mu_m_tot_n"] {
        assert!(pp.get(key).is_some(), "per_peak lacks {key}");
    }
    let names: Vec<&str> = v["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["coulomb", "viscous", "coulomb+viscous"]);
    let expect = [
        vec!["friction_n", "omega_rad_s", "t_release_s", "offset_m"],
        vec!["damping_ratio", "omega_rad_s", "t_release_s", "offset_m"],
        vec![
            "friction_n",
            "damping_ratio",
            "omega_rad_s",
            "t_release_s",
            "offset_m",
        ],
    ];
    for (m, keys) in v["models"].as_array().unwrap().iter().zip(&expect) {
        for key in ["name", "params", "stderr", "rms_m", "aic", "bic"] {
            assert!(m.get(key).is_some(), "model lacks {key}");
        }
        for k in keys {
            assert!(
                m["params"][k].is_number() && m["stderr"][k].is_number(),
                "{} lacks {k}",
                m["name"]
            );
        }
    }
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    if let Ok(keep) = std::env::var("GDAMP_KEEP_PLOT") {
        std::fs::copy(&png, keep).unwrap();
    }

    // The human table, plain t,x columns and --k-n-m alone (no mass: no mu in m/s^2).
    let plain = write_csv(
        dir.path(),
        "plain.csv",
        "t,x",
        t.iter().zip(&x).map(|(t, x)| format!("{t},{x}")),
    );
    let (code, out, err) = gdamp(&["fit-friction", plain.to_str().unwrap(), "--k-n-m", "25.92"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("mu M_tot") && out.contains("best model (lowest BIC): coulomb"),
        "{out}"
    );
    assert!(out.contains("no mass given"), "{out}");
    // --column picks another displacement column.
    let other = write_csv(
        dir.path(),
        "other.csv",
        "t_s,y_m",
        t.iter().zip(&x).map(|(t, x)| format!("{t},{x}")),
    );
    let (code, _, err) = gdamp(&[
        "fit-friction",
        other.to_str().unwrap(),
        "--column",
        "y_m",
        "--k-n-m",
        "25.92",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
}

fn expect_error(args: &[&str], needle: &str) {
    let (code, out, err) = gdamp(args);
    assert_eq!(code, 2, "args {args:?}: stdout {out} stderr {err}");
    assert!(
        err.contains(needle),
        "args {args:?}: expected `{needle}` in: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_exits_2_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // One half cycle and a stop: the release and one turning point only.
    let (t, x) = coulomb(0.045, 3.0, 500.0);
    let short = trajectory_csv(d, "short.csv", &t, &x);
    expect_error(
        &["fit-friction", short.to_str().unwrap(), "--k-n-m", "25.92"],
        "fewer than 3 turning points",
    );

    let (t, x) = coulomb(0.004, 4.0, 250.0);
    let mut rows: Vec<String> = t.iter().zip(&x).map(|(t, x)| format!("{t},{x}")).collect();
    rows.swap(100, 101);
    let unordered = write_csv(d, "unordered.csv", "t_s,box_x_m", rows.into_iter());
    // Data row 101 (0-based; the header is line 1) is on line 103.
    expect_error(
        &[
            "fit-friction",
            unordered.to_str().unwrap(),
            "--k-n-m",
            "25.92",
        ],
        "unordered.csv:103",
    );
    expect_error(
        &[
            "fit-friction",
            unordered.to_str().unwrap(),
            "--k-n-m",
            "25.92",
        ],
        "strictly increasing",
    );

    let constant = write_csv(
        d,
        "constant.csv",
        "t_s,box_x_m",
        (0..1000).map(|i| format!("{},0.1", i as f64 / 250.0)),
    );
    expect_error(
        &[
            "fit-friction",
            constant.to_str().unwrap(),
            "--k-n-m",
            "25.92",
        ],
        "constant signal",
    );

    let good = trajectory_csv(d, "good.csv", &t, &x);
    expect_error(
        &[
            "fit-friction",
            good.to_str().unwrap(),
            "--k-n-m",
            "25.92",
            "--column",
            "box_y_m",
        ],
        "missing column",
    );
    let no_x = write_csv(d, "no_x.csv", "t_s,y", t.iter().map(|t| format!("{t},0")));
    expect_error(
        &["fit-friction", no_x.to_str().unwrap(), "--k-n-m", "25.92"],
        "missing column",
    );

    let g = good.to_str().unwrap();
    expect_error(
        &["fit-friction", g, "--k-n-m", "25", "--spring-k-n-m", "30"],
        "contradictory spring options",
    );
    expect_error(
        &[
            "fit-friction",
            g,
            "--k-n-m",
            "25",
            "--unloaded-hz",
            "1.23",
            "--box-mass-kg",
            "0.434",
        ],
        "contradictory spring options",
    );
    expect_error(
        &[
            "fit-friction",
            g,
            "--k-n-m",
            "25",
            "--particle-mass-kg",
            "0.004",
        ],
        "incomplete mass options",
    );
    expect_error(
        &["fit-friction", g, "--unloaded-hz", "1.23"],
        "needs --box-mass-kg",
    );
    expect_error(&["fit-friction", g], "no spring constant");
    expect_error(
        &["fit-friction", g, "--k-n-m", "25.92", "--peak", "40"],
        "only",
    );
    expect_error(
        &[
            "fit-friction",
            d.join("absent.csv").to_str().unwrap(),
            "--k-n-m",
            "25.92",
        ],
        "absent.csv",
    );
}
