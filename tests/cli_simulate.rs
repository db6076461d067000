//! `gdamp simulate` and `gdamp preset` through the binary: outputs, JSON,
//! determinism, and every kind of bad input (exit 2, a message naming it).

use std::path::Path;
use std::process::{Command, Output};

fn gdamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gdamp"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_bad(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for n in needles {
        assert!(err.contains(n), "stderr lacks `{n}`: {err}");
    }
}

#[test]
fn simulate_writes_outputs_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = gdamp(&[
        "simulate",
        "--preset",
        "bannerman2011",
        "--box-length-m",
        "0.065",
        "--duration-s",
        "1",
        "--particles",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    for key in [
        "events",
        "events_per_s",
        "wall_s",
        "energy_fraction_final",
        "t_loss_50_s",
        "t_loss_90_s",
        "t_loss_95_s",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let head = |f: &str| -> String {
        std::fs::read_to_string(out.join(f))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_string()
    };
    assert_eq!(
        head("trajectory.csv"),
        "t_s,box_x_m,box_v_m_s,granulate_x_m,granulate_v_m_s"
    );
    assert_eq!(
        head("energy.csv"),
        "t_s,box_j,spring_j,granulate_j,total_j,loss_pp_j,loss_end_walls_j,loss_side_walls_j,loss_dashpot_j"
    );
    assert_eq!(head("particles.csv"), "t_s,id,x_m,y_m,z_m");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["experiment"]["box"]["length_m"], 0.065);
    assert!(run["gdamp_version"].is_string() && run["events"].as_u64().unwrap() > 0);
    // 1 s at 1000 Hz: 1001 samples plus the header.
    assert_eq!(
        std::fs::read_to_string(out.join("trajectory.csv"))
            .unwrap()
            .lines()
            .count(),
        1002
    );
}

#[test]
fn same_seed_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = dir.path().join(name);
        let o = gdamp(&[
            "simulate",
            "--duration-s",
            "1",
            "--seed",
            "7",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(out.join("trajectory.csv")).unwrap()
    };
    assert_eq!(run("a"), run("b"));
}

#[test]
fn preset_show_round_trips_as_config() {
    let o = gdamp(&["preset", "show", "bannerman2011"]);
    assert!(o.status.success());
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("my.toml");
    std::fs::write(&cfg, &o.stdout).unwrap();
    let o = gdamp(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--duration-s",
        "0.5",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn bad_input_is_reported_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = String::from_utf8(gdamp(&["preset", "show", "bannerman2011"]).stdout).unwrap();

    assert_bad(
        &gdamp(&["simulate", "--preset", "nope"]),
        &["unknown preset", "bannerman2011"],
    );
    assert_bad(&gdamp(&["preset", "show", "nope"]), &["unknown preset"]);

    let unknown_key = write(d, "k.toml", &format!("{good}\n[box2]\nlength_m = 1\n"));
    assert_bad(
        &gdamp(&["simulate", "--config", &unknown_key]),
        &["k.toml", "box2"],
    );

    let typo = write(
        d,
        "t.toml",
        &good.replace("mass_kg = 0.434", "mas_kg = 0.434"),
    );
    assert_bad(
        &gdamp(&["simulate", "--config", &typo]),
        &["t.toml", "mas_kg"],
    );

    let text_value = write(d, "v.toml", &good.replace("e_pp = 0.75", "e_pp = \"high\""));
    assert_bad(
        &gdamp(&["simulate", "--config", &text_value]),
        &["v.toml", "e_pp"],
    );

    assert_bad(
        &gdamp(&["simulate", "--box-mass-kg", "-0.4"]),
        &["box.mass_kg", "positive"],
    );
    assert_bad(&gdamp(&["simulate", "--e-pp", "1.5"]), &["e_pp", "[0, 1]"]);
    assert_bad(&gdamp(&["simulate", "--e-pw", "-0.1"]), &["e_pw"]);
    assert_bad(
        &gdamp(&["simulate", "--box-width-m", "0.008"]),
        &["too small"],
    );
    assert_bad(
        &gdamp(&["simulate", "--n-particles", "400"]),
        &["too small"],
    );
    assert_bad(
        &gdamp(&["simulate", "--amplitude-m", "abc"]),
        &["--amplitude-m", "abc"],
    );
    assert_bad(&gdamp(&["simulate", "--gravity-m-s2", "1,2"]), &["X,Y,Z"]);
    assert_bad(
        &gdamp(&["simulate", "--config", "/no/such/file.toml"]),
        &["/no/such/file.toml"],
    );

    let overlapping = write(d, "p.csv", "x_m,y_m,z_m\n0,0,0\n0.005,0,0\n");
    assert_bad(
        &gdamp(&[
            "simulate",
            "--n-particles",
            "2",
            "--initial-positions",
            &overlapping,
        ]),
        &["p.csv:3", "overlapping"],
    );
    let outside = write(d, "q.csv", "x_m,y_m,z_m\n0.019,0,0\n");
    assert_bad(
        &gdamp(&[
            "simulate",
            "--n-particles",
            "1",
            "--initial-positions",
            &outside,
        ]),
        &["q.csv:2", "wall"],
    );
    let count = write(d, "c.csv", "x_m,y_m,z_m\n0,0,0\n");
    assert_bad(
        &gdamp(&["simulate", "--initial-positions", &count]),
        &["c.csv", "expected 37"],
    );
    assert_bad(
        &gdamp(&["simulate", "--scan-box-length-m", "0.1:0.05:0.01"]),
        &["TO >= FROM"],
    );
}
