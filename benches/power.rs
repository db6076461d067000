//! `gdamp power` speed on a 5 s record at 40 kHz (200 000 samples per channel):
//! CSV parsing of both files and the analysis, measured separately.
//!
//! cargo bench --bench power

use criterion::{criterion_group, criterion_main, Criterion};
use gdamp::power::{estimate_power, read_recording, PowerOptions};
use std::f64::consts::PI;
use std::io::Write;
use std::time::Duration;

fn write_record(dir: &std::path::Path, n: usize, fs: f64, fd: f64) {
    let w = 2.0 * PI * fd;
    let mut f = std::io::BufWriter::new(std::fs::File::create(dir.join("force.csv")).unwrap());
    let mut a = std::io::BufWriter::new(std::fs::File::create(dir.join("accel.csv")).unwrap());
    writeln!(f, "t_s,force_n").unwrap();
    writeln!(a, "t_s,accel_m_s2").unwrap();
    for i in 0..n {
        let t = i as f64 / fs;
        let x = 2e-3;
        let pulse = if (t * fd).fract() < 0.05 { 5.0 } else { 0.0 };
        writeln!(f, "{t:.9},{:.7e}", 4.0 * x * w * (w * t).cos() + pulse + 0.001 * ((i * 7919) % 101) as f64).unwrap();
        writeln!(a, "{t:.9},{:.7e}", -x * w * w * (w * t).sin() + 0.01 * ((i * 104729) % 97) as f64).unwrap();
    }
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    write_record(dir.path(), 200_000, 40_000.0, 23.7);
    let (fp, ap) = (dir.path().join("force.csv"), dir.path().join("accel.csv"));
    let mut g = c.benchmark_group("power_5s_40khz");
    g.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(4));
    g.bench_function("parse_both_files", |b| b.iter(|| read_recording(&fp, Some(&ap), None).unwrap()));
    let (f, a) = read_recording(&fp, Some(&ap), None).unwrap();
    g.bench_function("analyse_harmonics", |b| b.iter(|| estimate_power(&f, &a, &PowerOptions::default()).unwrap()));
    let given = PowerOptions { drive_hz: Some(23.7), ..Default::default() };
    g.bench_function("analyse_harmonics_given_drive", |b| b.iter(|| estimate_power(&f, &a, &given).unwrap()));
    let all = PowerOptions { all_bins: true, ..Default::default() };
    g.bench_function("analyse_all_bins", |b| b.iter(|| estimate_power(&f, &a, &all).unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
