//! Writes a synthetic shaker recording (force.csv, accel.csv) for benchmarks
//! and memory checks: a drive x = X sin(w t), a force of viscous + impact
//! pulses + enclosure inertia, 1 % noise, a DC offset and a 2 % drift.
//!
//! cargo run --release --example power_gen -- [OUT_DIR] [SAMPLES] [SAMPLE_HZ] [DRIVE_HZ]
//! (defaults: target/power_gen, 200000 samples at 40000 Hz, 23.7 Hz). 24000000 samples = 10 minutes.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;
use std::io::Write;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(args.get(1).map_or("target/power_gen", String::as_str));
    let n: usize = args
        .get(2)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(200_000);
    let fs: f64 = args
        .get(3)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(40_000.0);
    let fd: f64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(23.7);
    std::fs::create_dir_all(&out)?;
    let (x, c, m_enc) = (2e-3, 4.0, 0.4);
    let w = 2.0 * PI * fd;
    let period = 1.0 / fd;
    let (f0, tau, ti) = (8.0, 0.06 * period, 0.3 * period);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let noise_f = Normal::new(0.0, 0.01 * c * x * w)?;
    let noise_a = Normal::new(0.0, 0.01 * x * w * w)?;
    let dur = n as f64 / fs;
    let mut ff =
        std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(out.join("force.csv"))?);
    let mut fa =
        std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(out.join("accel.csv"))?);
    writeln!(ff, "t_s,force_n")?;
    writeln!(fa, "t_s,accel_m_s2")?;
    for i in 0..n {
        let t = i as f64 / fs;
        let v = x * w * (w * t).cos();
        let a = -x * w * w * (w * t).sin();
        let s = t.rem_euclid(period) - ti;
        let pulse = if (0.0..tau).contains(&s) {
            f0 * (PI * s / tau).sin()
        } else {
            0.0
        };
        let drift = 0.05 + 0.02 * t / dur;
        let f = c * v + pulse + m_enc * a + drift + noise_f.sample(&mut rng);
        let a = a + drift * x * w * w + noise_a.sample(&mut rng);
        writeln!(ff, "{t:.9},{f:.7e}")?;
        writeln!(fa, "{t:.9},{a:.7e}")?;
    }
    ff.flush()?;
    fa.flush()?;
    eprintln!(
        "wrote {n} samples at {fs} Hz, drive {fd} Hz, to {}",
        out.display()
    );
    Ok(())
}
