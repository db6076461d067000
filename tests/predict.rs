//! `gdamp predict` against the seeds' published numbers.

use gdamp::predict::*;
use std::process::Command;

fn gdamp_json(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_gdamp"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Rounds to `digits` decimals, as the seeds print.
fn round(v: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (v * s).round() / s
}

#[test]
fn l_opt_is_311_mm_with_the_seed_000_parameters() {
    let l = l_opt_m(&LOptInput {
        amplitude_m: 0.1075,
        box_mass_kg: 0.434,
        particle_mass_kg: 0.00404,
        n_particles: 37,
        layer_m: 0.0197,
    })
    .unwrap();
    assert_eq!(round(l * 1e3, 0), 311.0, "{l}");
    // The part without the layer is PHYSICS.md's 291.3 mm.
    let bare = l - 0.0197;
    assert_eq!(round(bare * 1e3, 1), 291.3);
    let v = gdamp_json(&[
        "predict",
        "l-opt",
        "--amplitude-m",
        "0.1075",
        "--box-mass-kg",
        "0.434",
        "--particle-mass-kg",
        "0.00404",
        "--n-particles",
        "37",
        "--layer-m",
        "0.0197",
        "--json",
    ]);
    assert!((v["l_opt_m"].as_f64().unwrap() - l).abs() < 1e-12);
    // Layer estimated from 37 beads of 10 mm in a 52 x 52 mm section at phi = 0.64: 11.2 mm.
    let layer = layer_m(37, 0.010, 0.052, 0.052, 0.64).unwrap();
    assert_eq!(round(layer * 1e3, 1), 11.2);
    let v = gdamp_json(&[
        "predict",
        "l-opt",
        "--amplitude-m",
        "0.1075",
        "--box-mass-kg",
        "0.434",
        "--particle-mass-kg",
        "0.00404",
        "--n-particles",
        "37",
        "--particle-diameter-m",
        "0.010",
        "--box-width-m",
        "0.052",
        "--box-height-m",
        "0.052",
        "--json",
    ]);
    assert!((v["l_opt_m"].as_f64().unwrap() - (bare + layer)).abs() < 1e-12);
}

fn gamma(f: f64, nu: f64, nu_max: f64) -> f64 {
    gamma_opt(&GammaOptInput {
        freq_hz: f,
        length_m: 0.040,
        fill_ratio: nu,
        nu_max,
        gravity_m_s2: 9.81,
    })
    .unwrap()
}

#[test]
fn gamma_opt_reproduces_seed_001_table_3() {
    let cp = [5.6, 22.3, 89.0];
    let lp = [3.1, 12.5, 49.9];
    for (i, f) in [20.0, 40.0, 80.0].into_iter().enumerate() {
        // Nominal packings with the fill ratio to four digits, 0.4663.
        assert_eq!(round(gamma(f, 0.4663, NU_MAX_CP), 1), cp[i], "CP {f} Hz");
        assert_eq!(round(gamma(f, 0.4663, NU_MAX_LP), 1), lp[i], "LP {f} Hz");
        // Or nu = 0.466 as printed, with nu_max = 0.6397 and 0.5496.
        assert_eq!(round(gamma(f, 0.466, 0.6397), 1), cp[i], "CP' {f} Hz");
        assert_eq!(round(gamma(f, 0.466, 0.5496), 1), lp[i], "LP' {f} Hz");
        // With 0.466 and the nominal values the table holds to 0.4 %.
        assert!((gamma(f, 0.466, NU_MAX_CP) / cp[i] - 1.0).abs() < 0.004 + 0.05 / cp[i]);
        assert!((gamma(f, 0.466, NU_MAX_LP) / lp[i] - 1.0).abs() < 0.004 + 0.05 / lp[i]);
    }
    let v = gdamp_json(&[
        "predict",
        "gamma-opt",
        "--freq-hz",
        "80",
        "--length-m",
        "0.040",
        "--packing",
        "lp",
        "--fill-ratio",
        "0.4663",
        "--json",
    ]);
    assert_eq!(round(v["gamma_opt"].as_f64().unwrap(), 1), 49.9);
    let v = gdamp_json(&[
        "predict",
        "gamma-opt",
        "--freq-hz",
        "80",
        "--length-m",
        "0.040",
        "--packing",
        "0.6397",
        "--fill-ratio",
        "0.466",
        "--json",
    ]);
    assert_eq!(round(v["gamma_opt"].as_f64().unwrap(), 1), 89.0);
    // Fill ratio from seed 001 Table 2: 1659 beads of 3 mm in a 40 mm x 40 mm cylinder.
    let vol = std::f64::consts::PI * 0.02f64.powi(2) * 0.040;
    assert_eq!(round(fill_ratio(1659, 0.003, vol).unwrap(), 3), 0.467);
    let v = gdamp_json(&[
        "predict",
        "gamma-opt",
        "--freq-hz",
        "20",
        "--length-m",
        "0.040",
        "--n-particles",
        "1659",
        "--particle-diameter-m",
        "0.003",
        "--enclosure-volume-m3",
        &vol.to_string(),
        "--json",
    ]);
    assert_eq!(round(v["gamma_opt"].as_f64().unwrap(), 1), 5.6);
}

#[test]
fn a_crit_is_28_5_mm_for_a_clearance_of_89_4_mm() {
    assert_eq!(round(a_crit_m(0.0894).unwrap() * 1e3, 1), 28.5);
    let v = gdamp_json(&["predict", "a-crit", "--clearance-m", "0.0894", "--json"]);
    assert_eq!(round(v["a_crit_m"].as_f64().unwrap() * 1e3, 1), 28.5);
}

#[test]
fn e_max_and_system_hz() {
    // E_max = 4 m_p X^2 w^2; from Gamma: X = Gamma g / w^2, so E_max = 4 m_p (Gamma g / w)^2.
    let (m, f, x) = (0.0279, 40.0, 0.001);
    let w = 2.0 * std::f64::consts::PI * f;
    let e = e_max_j(m, x, f).unwrap();
    assert!((e - 4.0 * m * x * x * w * w).abs() < 1e-15);
    let gamma = x * w * w / 9.81;
    let xg = amplitude_from_gamma_m(gamma, f, 9.81).unwrap();
    assert!((e_max_j(m, xg, f).unwrap() - 4.0 * m * (gamma * 9.81 / w).powi(2)).abs() < 1e-12);
    let v = gdamp_json(&[
        "predict",
        "e-max",
        "--particle-mass-kg",
        "0.0279",
        "--freq-hz",
        "40",
        "--amplitude-m",
        "0.001",
        "--json",
    ]);
    assert!((v["e_max_j"].as_f64().unwrap() - e).abs() < 1e-12);
    let v = gdamp_json(&[
        "predict",
        "e-max",
        "--particle-mass-kg",
        "0.0279",
        "--freq-hz",
        "40",
        "--gamma",
        &gamma.to_string(),
        "--json",
    ]);
    assert!((v["e_max_j"].as_f64().unwrap() - e).abs() < 1e-9);

    // PHYSICS.md: 1.23 Hz unloaded gives 1.061 Hz loaded for seed 000.
    let fs = system_hz(1.23, 0.434, 0.00404, 37).unwrap();
    assert_eq!(round(fs, 3), 1.061);
    let v = gdamp_json(&[
        "predict",
        "system-hz",
        "--unloaded-hz",
        "1.23",
        "--box-mass-kg",
        "0.434",
        "--particle-mass-kg",
        "0.00404",
        "--n-particles",
        "37",
        "--json",
    ]);
    assert!((v["system_hz"].as_f64().unwrap() - fs).abs() < 1e-12);
    let k = 0.434 * (2.0 * std::f64::consts::PI * 1.23f64).powi(2);
    let v = gdamp_json(&[
        "predict",
        "system-hz",
        "--spring-k-n-m",
        &k.to_string(),
        "--box-mass-kg",
        "0.434",
        "--particle-mass-kg",
        "0.00404",
        "--n-particles",
        "37",
        "--json",
    ]);
    assert!((v["system_hz"].as_f64().unwrap() - fs).abs() < 1e-9);
}

#[test]
fn bad_predict_input_exits_2() {
    for args in [
        vec!["predict", "a-crit", "--clearance-m", "-1"],
        vec![
            "predict",
            "gamma-opt",
            "--freq-hz",
            "20",
            "--length-m",
            "0.04",
            "--fill-ratio",
            "0.7",
        ],
        vec![
            "predict",
            "gamma-opt",
            "--freq-hz",
            "20",
            "--length-m",
            "0.04",
            "--fill-ratio",
            "0.4",
            "--packing",
            "xx",
        ],
        vec![
            "predict",
            "l-opt",
            "--amplitude-m",
            "0.1",
            "--box-mass-kg",
            "0.4",
            "--particle-mass-kg",
            "0.004",
            "--n-particles",
            "37",
        ],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_gdamp"))
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("error"), "{err}");
    }
}
