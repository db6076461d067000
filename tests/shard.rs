//! `--shard I/N` and `gdamp merge` through the binary: N shards run on one
//! machine and merged give the single run's table byte for byte; bad specs
//! and inconsistent shards exit 2 with a message naming the problem.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gdamp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gdamp"))
        .args(args)
        .output()
        .expect("run gdamp")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Exit 2, no panic, and every needle in the message.
fn assert_bad(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "message lacks `{n}`: {err}");
    }
}

/// A viscous-damper recording (force 5 N s/m times velocity) at drive `fd` Hz.
fn write_recording(dir: &Path, fd: f64, mass_kg: Option<f64>) {
    std::fs::create_dir_all(dir).unwrap();
    let (fs, n) = (4000.0, 2345);
    let w = 2.0 * PI * fd;
    let (mut f, mut a) = (
        String::from("t_s,force_n\n"),
        String::from("t_s,accel_m_s2\n"),
    );
    for i in 0..n {
        let t = i as f64 / fs;
        writeln!(f, "{t},{}", 5.0 * 1e-3 * w * (w * t).cos()).unwrap();
        writeln!(a, "{t},{}", -1e-3 * w * w * (w * t).sin()).unwrap();
    }
    std::fs::write(dir.join("force.csv"), f).unwrap();
    std::fs::write(dir.join("accel.csv"), a).unwrap();
    if let Some(m) = mass_kg {
        std::fs::write(
            dir.join("meta.toml"),
            format!("particle_mass_kg = {m}\nfreq_hz = {fd}\n"),
        )
        .unwrap();
    }
}

/// Seven recordings, one of them broken (its failure row holds a message).
fn power_batch(root: &Path) -> PathBuf {
    let dir = root.join("recordings");
    for (k, fd) in [25.0, 40.0, 30.0, 55.0, 35.0, 45.0].iter().enumerate() {
        write_recording(
            &dir.join(format!("r{k}_{fd}hz")),
            *fd,
            (k % 2 == 0).then_some(0.02),
        );
    }
    let bad = dir.join("r3b_broken");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("force.csv"), "t_s,force_n\n").unwrap();
    std::fs::write(bad.join("accel.csv"), "t_s,accel_m_s2\n").unwrap();
    dir
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn power_batch_shards_merge_to_the_single_run_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = power_batch(tmp.path());
    let single = tmp.path().join("single");
    let o = gdamp(&["power", "--batch", s(&dir), "--out", s(&single)]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let want = read(&single.join("map.csv"));
    assert_eq!(String::from_utf8_lossy(&want).lines().count(), 8);

    let shards = tmp.path().join("shards");
    let mut rows = 0;
    for i in 0..3 {
        let spec = format!("{i}/3");
        let o = gdamp(&[
            "power",
            "--batch",
            s(&dir),
            "--out",
            s(&shards),
            "--shard",
            &spec,
            "--json",
        ]);
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
        assert_eq!(v["shard"], spec.as_str());
        assert_eq!(v["recordings_total"], 7);
        // 7 recordings sorted by name in 3 contiguous blocks of 2, 2, 3: the broken
        // one (r3b_broken, 5th) is in shard 2
        let n = v["recordings"].as_u64().unwrap();
        assert_eq!(n, [2, 2, 3][i]);
        assert_eq!(
            o.status.code(),
            Some(if i == 2 { 1 } else { 0 }),
            "{}",
            stderr(&o)
        );
        rows += n;
        assert!(shards.join(format!("map.shard-{i}-of-3.json")).exists());
        assert!(shards.join(format!("map.shard-{i}-of-3.png")).exists());
    }
    assert_eq!(rows, 7);
    assert!(!shards.join("map.csv").exists());
    let o = gdamp(&["merge", s(&shards.join("map.csv")), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(
        (v["shards"].as_u64(), v["rows"].as_u64()),
        (Some(3), Some(7))
    );
    assert_eq!(
        read(&shards.join("map.csv")),
        want,
        "merged map.csv differs"
    );

    // shards named one by one, in any order, into another file
    let other = tmp.path().join("elsewhere/map.csv");
    let names: Vec<String> = [2, 0, 1]
        .iter()
        .map(|i| s(&shards.join(format!("map.shard-{i}-of-3.csv"))).to_string())
        .collect();
    let mut args = vec!["merge", "--out", s(&other)];
    args.extend(names.iter().map(String::as_str));
    let o = gdamp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(read(&other), want);
}

#[test]
fn box_length_and_amplitude_scans_merge_to_the_single_run() {
    let tmp = tempfile::tempdir().unwrap();
    let scan = |out: &Path, shard: Option<&str>| {
        let mut a = vec![
            "simulate",
            "--preset",
            "bannerman2011",
            "--scan-box-length-m",
            "0.06:0.12:0.01",
            "--duration-s",
            "6",
            "--ensemble",
            "2",
            "--out",
            s(out),
        ];
        if let Some(sh) = shard {
            a.extend(["--shard", sh]);
        }
        let o = gdamp(&a);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let single = tmp.path().join("single");
    scan(&single, None);
    let shards = tmp.path().join("shards");
    for i in 0..3 {
        scan(&shards, Some(&format!("{i}/3")));
    }
    let o = gdamp(&["merge", s(&shards.join("scan.csv"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = read(&single.join("scan.csv"));
    // the scan reached 95 % at some lengths, so the rows hold real times
    assert!(String::from_utf8_lossy(&want)
        .lines()
        .skip(1)
        .any(|l| !l.contains("NaN")));
    assert_eq!(read(&shards.join("scan.csv")), want);

    // 3 amplitudes over 4 shards: one shard is empty and still needed
    let amp = |out: &Path, shard: Option<&str>| {
        let mut a = vec![
            "simulate",
            "--preset",
            "sack2013",
            "--scan-amplitude-m",
            "0.02:0.03:0.005",
            "--duration-s",
            "3",
            "--out",
            s(out),
        ];
        if let Some(sh) = shard {
            a.extend(["--shard", sh]);
        }
        let o = gdamp(&a);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    amp(&single, None);
    for i in 0..4 {
        amp(&shards, Some(&format!("{i}/4")));
    }
    let m0 = std::fs::read_to_string(shards.join("amplitude_scan.shard-0-of-4.json")).unwrap();
    let m0: serde_json::Value = serde_json::from_str(&m0).unwrap();
    assert_eq!(m0["rows"], 0, "{m0}");
    std::fs::rename(
        shards.join("amplitude_scan.shard-0-of-4.csv"),
        tmp.path().join("aside.csv"),
    )
    .unwrap();
    let o = gdamp(&["merge", s(&shards.join("amplitude_scan.csv"))]);
    assert_bad(
        &o,
        &[
            "missing 1 of 4 shards: 0",
            "amplitude_scan.shard-0-of-4.csv",
        ],
    );
    std::fs::rename(
        tmp.path().join("aside.csv"),
        shards.join("amplitude_scan.shard-0-of-4.csv"),
    )
    .unwrap();
    let o = gdamp(&["merge", s(&shards.join("amplitude_scan.csv"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        read(&shards.join("amplitude_scan.csv")),
        read(&single.join("amplitude_scan.csv"))
    );
}

fn write_frames(dir: &Path, n: usize, shift_px: f64) {
    use gdamp::render::frames::{render_frame, Disc, FrameOptions, Scene};
    std::fs::create_dir_all(dir).unwrap();
    for k in 0..n {
        let scene = Scene {
            width: 100,
            height: 60,
            discs: vec![
                Disc::new(30.0 + shift_px + k as f64, 30.5, 10.0),
                Disc::new(70.0, 40.0 - k as f64, 10.0),
            ],
            outline: None,
        };
        let f = render_frame(&scene, &FrameOptions::default(), k as u64).unwrap();
        gdamp::track::frames_io::write_png(&dir.join(format!("f{k}.png")), &f).unwrap();
    }
}

#[test]
fn track_over_folders_shards_and_merges_like_one_run() {
    let tmp = tempfile::tempdir().unwrap();
    let names = ["cam_d", "cam_a", "cam_c", "cam_b"];
    let folders: Vec<PathBuf> = names
        .iter()
        .map(|n| tmp.path().join("in").join(n))
        .collect();
    for (k, f) in folders.iter().enumerate() {
        write_frames(f, 4, k as f64);
    }
    let track = |out: &Path, dirs: &[PathBuf], shard: Option<&str>| {
        let mut a = vec![
            "track",
            "--out",
            s(out),
            "--fps",
            "100",
            "--scale-m-per-px",
            "0.001",
        ];
        a.extend(["--radius-px", "10", "--no-box"]);
        a.extend(dirs.iter().map(|d| s(d)));
        if let Some(sh) = shard {
            a.extend(["--shard", sh]);
        }
        let o = gdamp(&a);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let single = tmp.path().join("single");
    track(&single, &folders, None);
    let table = String::from_utf8(read(&single.join("folders.csv"))).unwrap();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(
        lines[0],
        "folder,frames,frames_failed,detections,tracks,frames_with_box,status,error"
    );
    // sorted by folder name, 4 frames of 2 discs each
    assert_eq!(lines[1], "cam_a,4,0,8,2,0,ok,");
    assert!(lines[4].starts_with("cam_d,4,0,8,"), "{table}");
    // a folder tracked alone writes what the batch wrote into its subfolder
    let alone = tmp.path().join("alone");
    track(&alone, &folders[2..3], None);
    for f in ["detections.csv", "tracks.csv", "trajectory.csv"] {
        assert_eq!(
            read(&alone.join(f)),
            read(&single.join("cam_c").join(f)),
            "{f}"
        );
    }
    let shards = tmp.path().join("shards");
    for i in 0..3 {
        track(&shards, &folders, Some(&format!("{i}/3")));
    }
    let o = gdamp(&["merge", s(&shards.join("folders.csv"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(read(&shards.join("folders.csv")), table.as_bytes());
    for n in names {
        assert_eq!(
            read(&shards.join(n).join("tracks.csv")),
            read(&single.join(n).join("tracks.csv"))
        );
    }
    // two folders of one name would write into one subfolder
    let twin = tmp.path().join("other").join("cam_a");
    write_frames(&twin, 2, 0.0);
    let o = gdamp(&[
        "track",
        "--out",
        s(&tmp.path().join("x")),
        "--fps",
        "100",
        "--scale-m-per-px",
        "0.001",
        "--radius-px",
        "10",
        s(&folders[1]),
        s(&twin),
    ]);
    assert_bad(&o, &["cam_a", "folder names must differ"]);
}

/// A short sack2013 experiment (1 s transient, 4 recorded periods at
/// 5 kHz), three simulated recordings of it and a broken one.
fn shaker_batch(root: &Path) -> (PathBuf, PathBuf) {
    let mut e = gdamp::config::preset("sack2013").unwrap();
    let d = e.drive.as_mut().unwrap();
    d.enclosure_mass_kg = 0.5;
    d.transient_s = 1.0;
    e.run.duration_s = 2.0;
    e.run.sample_hz = 5_000.0;
    let cfg = root.join("exp.toml");
    std::fs::write(&cfg, e.to_toml()).unwrap();
    let dir = root.join("recordings");
    for k in 0..3 {
        let mut r = e.clone();
        r.run.seed = 40 + k;
        r.sensors.force.gain = [1.0, 1.0, 1.05][k as usize];
        let run = gdamp::sim::simulate(&r, &Default::default()).unwrap();
        gdamp::sim::write_run(&run, &r, &dir.join(format!("r{k}"))).unwrap();
    }
    let bad = dir.join("r1b_broken");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("force.csv"), "t_s,force_n\n").unwrap();
    (cfg, dir)
}

#[test]
fn diagnose_each_shards_merge_to_the_single_run_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, dir) = shaker_batch(tmp.path());
    let diagnose = |table: &Path, shard: Option<&str>| {
        let mut args = vec![
            "diagnose",
            "--config",
            s(&cfg),
            "--batch",
            s(&dir),
            "--ensemble",
            "4",
            "--each",
            s(table),
            "--json",
        ];
        if let Some(spec) = shard {
            args.extend(["--shard", spec]);
        }
        gdamp(&args)
    };
    let single = tmp.path().join("single/each.csv");
    let o = diagnose(&single, None);
    // the broken recording fails (exit 1), the others are diagnosed
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    assert_eq!(v["recordings"], 4);
    assert_eq!(v["failed"], 1);
    let want = read(&single);
    let text = String::from_utf8_lossy(&want).into_owned();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], gdamp::diagnose::shaker::each::EACH_HEADER);
    assert_eq!(lines.len(), 5);
    // sorted by name; the broken one's row says why
    assert!(lines[1].starts_with("r0,ok,"), "{}", lines[1]);
    assert!(lines[3].starts_with("r1b_broken,failed,"), "{}", lines[3]);
    assert!(lines[3].contains("accel.csv"), "{}", lines[3]);
    // the 5 % force gain planted in r2 is among its explanations
    assert!(lines[4].starts_with("r2,ok,"), "{}", lines[4]);
    assert!(lines[4].contains("force-gain"), "{}", lines[4]);

    let shards = tmp.path().join("shards/each.csv");
    for (i, n) in [(0, 2), (1, 2)] {
        let spec = format!("{i}/2");
        let o = diagnose(&shards, Some(&spec));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
        assert_eq!(
            (v["shard"].as_str(), v["recordings"].as_u64()),
            (Some(spec.as_str()), Some(n))
        );
        assert_eq!(v["recordings_total"], 4);
    }
    let o = gdamp(&["merge", s(&shards)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(read(&shards), want, "merged each.csv differs");

    // --shard needs --each, --each needs --batch
    let o = gdamp(&[
        "diagnose",
        "--config",
        s(&cfg),
        "--batch",
        s(&dir),
        "--shard",
        "0/2",
    ]);
    assert_bad(&o, &["--each"]);
}

#[test]
fn bad_shard_specs_exit_2_with_the_expected_form() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rec");
    write_recording(&dir.join("a"), 30.0, None);
    for (spec, needle) in [
        ("3/3", "0 <= I < N"),
        ("3/3", "--array=0-2"),
        ("5/3", "got 5/3"),
        ("0/0", "at least 1"),
        ("x", "expected I/N"),
        ("1/2/3", "expected I/N"),
        ("-1/3", "expected I/N"),
        ("", "expected I/N"),
    ] {
        let o = gdamp(&["power", "--batch", s(&dir), &format!("--shard={spec}")]);
        assert_bad(&o, &[needle, "--shard"]);
    }
    let o = gdamp(&["simulate", "--preset", "bannerman2011", "--shard", "0/2"]);
    assert_bad(&o, &["--shard splits a scan"]);
}

/// Three shards of `power --batch` (the recordings of `dir`) into `out`.
fn power_shards(dir: &Path, out: &Path, extra: &[&str]) {
    for i in 0..3 {
        let spec = format!("{i}/3");
        let mut a = vec![
            "power",
            "--batch",
            s(dir),
            "--out",
            s(out),
            "--shard",
            &spec,
        ];
        a.extend(extra);
        let o = gdamp(&a);
        assert!(o.status.code() != Some(2), "{}", stderr(&o));
    }
}

#[test]
fn merge_rejects_missing_duplicate_changed_and_foreign_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = power_batch(tmp.path());
    let a = tmp.path().join("a");
    power_shards(&dir, &a, &[]);
    let shard = |d: &Path, i: usize| d.join(format!("map.shard-{i}-of-3.csv"));
    let merge = |inputs: &[&Path]| {
        let out = tmp.path().join("merged.csv");
        let mut args = vec!["merge", "--out", s(&out)];
        args.extend(inputs.iter().map(|p| s(p)));
        gdamp(&args)
    };

    // missing: shards 0 and 2 only
    assert_bad(
        &merge(&[&shard(&a, 0), &shard(&a, 2)]),
        &["missing 1 of 3 shards: 1", "map.shard-1-of-3.csv"],
    );
    // duplicate: shard 1 of the same run, from a copy in another folder
    let b = tmp.path().join("b");
    std::fs::create_dir_all(&b).unwrap();
    for ext in ["csv", "json"] {
        std::fs::copy(
            a.join(format!("map.shard-1-of-3.{ext}")),
            b.join(format!("map.shard-1-of-3.{ext}")),
        )
        .unwrap();
    }
    assert_bad(
        &merge(&[&shard(&a, 0), &shard(&a, 1), &shard(&b, 1), &shard(&a, 2)]),
        &["duplicate shard 1/3", "also given as"],
    );
    // another split of the same batch: shard 1 of 2
    let e = tmp.path().join("e");
    let o = gdamp(&[
        "power",
        "--batch",
        s(&dir),
        "--out",
        s(&e),
        "--shard",
        "1/2",
    ]);
    assert!(o.status.code() != Some(2), "{}", stderr(&o));
    assert_bad(
        &merge(&[&shard(&a, 0), &e.join("map.shard-1-of-2.csv")]),
        &["shards from different runs", "split into 2 shards vs 3"],
    );
    // manifests name their tables: the same merge as from the tables
    let o = gdamp(&[
        "merge",
        "--out",
        s(&tmp.path().join("from_json.csv")),
        s(&a.join("map.shard-0-of-3.json")),
        s(&a.join("map.shard-1-of-3.json")),
        s(&a.join("map.shard-2-of-3.json")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // every file of the shards, as `DIR/map.shard-*` would list them
    let mut all: Vec<PathBuf> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    all.sort();
    assert_eq!(all.len(), 9);
    let from_all = tmp.path().join("from_all.csv");
    let mut args = vec!["merge", "--out", s(&from_all)];
    args.extend(all.iter().map(|p| s(p)));
    let o = gdamp(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = gdamp(&[
        "power",
        "--batch",
        s(&dir),
        "--out",
        s(&tmp.path().join("one")),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_eq!(
        read(&tmp.path().join("from_json.csv")),
        read(&tmp.path().join("one/map.csv"))
    );
    assert_eq!(read(&from_all), read(&tmp.path().join("one/map.csv")));
    // a different header: the table of another command
    let scan = tmp.path().join("scan");
    let o = gdamp(&[
        "simulate",
        "--preset",
        "bannerman2011",
        "--scan-box-length-m",
        "0.06:0.08:0.01",
        "--duration-s",
        "0.2",
        "--ensemble",
        "1",
        "--out",
        s(&scan),
        "--shard",
        "1/3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_bad(
        &merge(&[
            &shard(&a, 0),
            &scan.join("scan.shard-1-of-3.csv"),
            &shard(&a, 2),
        ]),
        &[
            "scan.shard-1-of-3.csv",
            "header differs",
            "box_length_m,",
            "drive_hz,",
        ],
    );
    // different settings: shard 1 run with another window
    let c = tmp.path().join("c");
    power_shards(&dir, &c, &["--window", "periods"]);
    assert_bad(
        &merge(&[&shard(&a, 0), &shard(&c, 1), &shard(&a, 2)]),
        &[
            "shards from different runs",
            "different settings",
            "map.shard-1-of-3.json",
        ],
    );
    // a different item list: a recording added after shard 0 ran
    write_recording(&dir.join("r9_late"), 30.0, None);
    let d = tmp.path().join("d");
    power_shards(&dir, &d, &[]);
    assert_bad(
        &merge(&[&shard(&a, 0), &shard(&d, 1), &shard(&d, 2)]),
        &[
            "shards from different runs",
            "different item lists (8 items",
            "7 items",
        ],
    );
    // a shard table edited after it was written
    let mut text = std::fs::read_to_string(shard(&a, 2)).unwrap();
    text.push_str("1,2,3\n");
    std::fs::write(shard(&a, 2), text).unwrap();
    assert_bad(
        &merge(&[&a.join("map.csv")]),
        &[
            "map.shard-2-of-3.csv",
            "changed since shard 2/3 wrote it",
            "4 data rows (manifest: 3)",
        ],
    );
    // a shard without its manifest, and a name with no shards beside it
    std::fs::remove_file(a.join("map.shard-0-of-3.json")).unwrap();
    assert_bad(
        &merge(&[&shard(&a, 0)]),
        &["map.shard-0-of-3.json", "manifest of shard 0/3"],
    );
    assert_bad(
        &merge(&[&b.join("scan.csv")]),
        &["no shards found", "scan.shard-I-of-N.csv"],
    );
    assert!(!tmp.path().join("merged.csv").exists());
}
