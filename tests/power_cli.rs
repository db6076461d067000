//! `gdamp power` through the binary: bad input gives exit 2 and a message
//! naming the file; good input gives one JSON object; batches report failures.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gdamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gdamp")).args(args).output().expect("run gdamp")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes a viscous-damper record: `fs` Hz, `n` samples, drive `fd` Hz.
fn write_pair(dir: &Path, fs: f64, n: usize, fd: f64) -> (PathBuf, PathBuf) {
    let w = 2.0 * PI * fd;
    let (mut f, mut a) = (String::from("t_s,force_n\n"), String::from("t_s,accel_m_s2\n"));
    for i in 0..n {
        let t = i as f64 / fs;
        writeln!(f, "{t},{}", 5.0 * 1e-3 * w * (w * t).cos()).unwrap();
        writeln!(a, "{t},{}", -1e-3 * w * w * (w * t).sin()).unwrap();
    }
    let (fp, ap) = (dir.join("force.csv"), dir.join("accel.csv"));
    std::fs::write(&fp, f).unwrap();
    std::fs::write(&ap, a).unwrap();
    (fp, ap)
}

fn expect_bad(force: &Path, accel: &Path, named: &Path, what: &str) {
    let o = gdamp(&["power", force.to_str().unwrap(), accel.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{what}: {err}");
    let name = named.file_name().unwrap().to_str().unwrap();
    assert!(err.contains(name), "{what}: message does not name {name}: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
}

#[test]
fn good_pair_gives_one_json_object_with_the_issue_keys() {
    let d = tempfile::tempdir().unwrap();
    let (f, a) = write_pair(d.path(), 2000.0, 2345, 21.3);
    let plot = d.path().join("p.png");
    let o = gdamp(&[
        "power",
        f.to_str().unwrap(),
        a.to_str().unwrap(),
        "--json",
        "--particle-mass-kg",
        "0.01",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    for key in [
        "drive_hz",
        "cycles_used",
        "power_w",
        "energy_per_cycle_j",
        "displacement_amplitude_m",
        "velocity_amplitude_m_s",
        "gamma",
        "power_std_w",
        "harmonics",
        "efficiency",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    let w = 2.0 * PI * 21.3;
    let truth = 5.0 * (1e-3 * w).powi(2) / 2.0;
    let p = v["power_w"].as_f64().unwrap();
    assert!((p - truth).abs() < 1e-5 * truth, "{p} vs {truth}");
    assert!(v["harmonics"][0]["power_w"].as_f64().is_some());
    assert!(v["efficiency"].as_f64().unwrap() > 0.0);
    let png = std::fs::read(&plot).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn single_file_with_columns() {
    let d = tempfile::tempdir().unwrap();
    let fd = 15.0;
    let w = 2.0 * PI * fd;
    let mut s = String::from("time,f,acc\n");
    for i in 0..3001 {
        let t = i as f64 / 1500.0;
        writeln!(s, "{t},{},{}", 2.0 * (w * t).cos(), -w * (w * t).sin()).unwrap();
    }
    let p = d.path().join("both.csv");
    std::fs::write(&p, s).unwrap();
    let o = gdamp(&["power", p.to_str().unwrap(), "--columns", "time,f,acc", "--json", "--drive-hz", "15"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let truth = 2.0 * 1.0 / 2.0;
    assert!((v["power_w"].as_f64().unwrap() - truth).abs() < 1e-6);
    assert_eq!(v["drive_source"], "given");
}

#[test]
fn bad_inputs_exit_2_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let (f, a) = write_pair(d.path(), 2000.0, 2345, 21.3);
    let put = |name: &str, text: &str| {
        let p = d.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let good_a = std::fs::read_to_string(&a).unwrap();
    let good_f = std::fs::read_to_string(&f).unwrap();

    let empty = put("empty.csv", "");
    expect_bad(&f, &empty, &empty, "empty file");

    let missing = put("missing.csv", &good_a.replacen("accel_m_s2", "acceleration", 1));
    expect_bad(&f, &missing, &missing, "missing column");

    let mut lines: Vec<String> = good_f.lines().map(String::from).collect();
    lines[10] = "0.0045,abc".into();
    let text = put("text.csv", &(lines.join("\n") + "\n"));
    expect_bad(&text, &a, &text, "text in a number");
    let o = gdamp(&["power", text.to_str().unwrap(), a.to_str().unwrap()]);
    assert!(stderr(&o).contains(":11:"), "line number: {}", stderr(&o));

    let mut lines: Vec<String> = good_a.lines().map(String::from).collect();
    lines[20] = format!("{},NaN", 19.0 / 2000.0);
    let nan = put("nan.csv", &(lines.join("\n") + "\n"));
    expect_bad(&f, &nan, &nan, "NaN");

    let mut lines: Vec<String> = good_a.lines().map(String::from).collect();
    lines.swap(30, 31);
    let nonmono = put("nonmono.csv", &(lines.join("\n") + "\n"));
    expect_bad(&f, &nonmono, &nonmono, "non-monotonic time");
    let o = gdamp(&["power", f.to_str().unwrap(), nonmono.to_str().unwrap()]);
    assert!(stderr(&o).contains(":32:"), "line: {}", stderr(&o));

    let sub = tempfile::tempdir().unwrap();
    let (_, a_slow) = write_pair(sub.path(), 1000.0, 2345, 21.3);
    expect_bad(&f, &a_slow, &a_slow, "different sample rates");

    let short = tempfile::tempdir().unwrap();
    let (fs_, as_) = write_pair(short.path(), 2000.0, 150, 21.3); // 1.6 periods
    let o = gdamp(&["power", fs_.to_str().unwrap(), as_.to_str().unwrap(), "--drive-hz", "21.3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("accel.csv") && stderr(&o).contains("too short"), "{}", stderr(&o));

    let silent: String = good_a
        .lines()
        .enumerate()
        .map(|(i, l)| if i == 0 { l.to_string() } else { format!("{},0.5", l.split(',').next().unwrap()) })
        .collect::<Vec<_>>()
        .join("\n");
    let silent = put("silent.csv", &(silent + "\n"));
    expect_bad(&f, &silent, &silent, "silent accelerometer");
    let o = gdamp(&["power", f.to_str().unwrap(), silent.to_str().unwrap()]);
    assert!(stderr(&o).contains("silent"), "{}", stderr(&o));

    // A jittered time stamp: non-uniform sampling, line and size named.
    let mut lines: Vec<String> = good_a.lines().map(String::from).collect();
    let parts: Vec<String> = lines[40].split(',').map(String::from).collect();
    lines[40] = format!("{},{}", parts[0].parse::<f64>().unwrap() + 2e-4, parts[1]);
    let jitter = put("jitter.csv", &(lines.join("\n") + "\n"));
    expect_bad(&f, &jitter, &jitter, "non-uniform sampling");
    let o = gdamp(&["power", f.to_str().unwrap(), jitter.to_str().unwrap()]);
    assert!(stderr(&o).contains("non-uniform") && stderr(&o).contains(":41:"), "{}", stderr(&o));
}

#[test]
fn batch_writes_sorted_map_and_reports_failures_with_exit_1() {
    let d = tempfile::tempdir().unwrap();
    for (name, fd, mp) in [("b_40hz", 40.0, Some(0.02)), ("a_20hz", 20.0, None)] {
        let sub = d.path().join(name);
        std::fs::create_dir(&sub).unwrap();
        write_pair(&sub, 4000.0, 4567, fd);
        if let Some(m) = mp {
            std::fs::write(sub.join("meta.toml"), format!("particle_mass_kg = {m}\nfreq_hz = {fd}\namplitude_m = 0.001\n")).unwrap();
        }
    }
    let bad = d.path().join("c_broken");
    std::fs::create_dir(&bad).unwrap();
    std::fs::write(bad.join("force.csv"), "t_s,force_n\n").unwrap();
    std::fs::write(bad.join("accel.csv"), "t_s,accel_m_s2\n").unwrap();
    let o = gdamp(&["power", "--batch", d.path().to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("c_broken") && stderr(&o).contains("1 of 3"), "{}", stderr(&o));
    let map = std::fs::read_to_string(d.path().join("map.csv")).unwrap();
    let lines: Vec<&str> = map.lines().collect();
    assert!(lines[0].starts_with("drive_hz,gamma,power_w,energy_per_cycle_j,efficiency,"), "{}", lines[0]);
    assert_eq!(lines.len(), 4);
    assert!(lines[1].contains("a_20hz,ok") && lines[2].contains("b_40hz,ok") && lines[3].contains("c_broken,failed"), "{map}");
    let drive: f64 = lines[2].split(',').next().unwrap().parse().unwrap();
    assert!((drive - 40.0).abs() < 1e-6);
    let eff: f64 = lines[2].split(',').nth(4).unwrap().parse().unwrap();
    // P = c <v^2> = 5 (X w)^2 / 2; E_max = 4 m_p X^2 w^2 -> eps = 5 / (8 m_p f_d) ... times 2 pi / w
    let w = 2.0 * PI * 40.0;
    let want = (5.0 * (1e-3 * w).powi(2) / 2.0 / 40.0) / (4.0 * 0.02 * (1e-3f64).powi(2) * w * w);
    assert!((eff - want).abs() < 1e-5 * want, "{eff} vs {want}");
    assert!(d.path().join("map.png").exists());
    // Deterministic: a second run writes the same map.
    let _ = gdamp(&["power", "--batch", d.path().to_str().unwrap()]);
    assert_eq!(std::fs::read_to_string(d.path().join("map.csv")).unwrap(), map);
}
