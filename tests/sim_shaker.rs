//! The simulated shaker (sack2013, seed 004): the efficiency against drive
//! amplitude, from the collision losses and from the power estimator, peaks
//! near A_crit = L_g / pi = 28.5 mm, rising below and falling beyond.

use gdamp::config::preset;
use gdamp::sim::scan::scan_amplitude;

#[test]
fn sack2013_efficiency_peaks_near_a_crit() {
    let mut e = preset("sack2013").unwrap();
    e.run.duration_s = 4.0;
    let amps = [0.015, 0.02, 0.025, 0.03, 0.035, 0.045, 0.06];
    let measure = |rec: &gdamp::sim::ShakerRecord| {
        let r = gdamp::power::measure_shaker_record(rec, &e)?;
        Ok((r.power_w, r.efficiency))
    };
    let scan = scan_amplitude(&e, &amps, false, &measure).unwrap();
    eprintln!("{}", scan.table());
    let a_crit = 0.0894 / std::f64::consts::PI;
    let peak = scan.peak_amplitude_m.unwrap();
    assert!(
        (peak - a_crit).abs() / a_crit < 0.2,
        "peak at {peak} m, A_crit {a_crit} m"
    );
    let eff: Vec<f64> = scan.points.iter().map(|p| p.efficiency_truth).collect();
    let k = amps.iter().position(|&a| a == peak).unwrap();
    assert!(
        eff[..=k].windows(2).all(|w| w[1] > w[0]),
        "not rising below the peak: {eff:?}"
    );
    assert!(
        eff[k..].windows(2).all(|w| w[1] < w[0]),
        "not falling beyond the peak: {eff:?}"
    );
    // The estimator agrees with the truth near and beyond the peak, where
    // the dissipation is large against the beads' kinetic-energy swings.
    for p in &scan.points[k..] {
        let m = p.efficiency_measured.unwrap();
        assert!(
            (m - p.efficiency_truth).abs() < 0.02 * p.efficiency_truth,
            "{p:?}"
        );
    }
}

#[test]
fn sensor_chain_is_applied_and_undone() {
    let mut e = preset("sack2013").unwrap();
    e.run.duration_s = 3.0;
    e.drive.as_mut().unwrap().enclosure_mass_kg = 0.8;
    e.sensors.accel.lag_s = 2e-4;
    e.sensors.accel.highpass_hz = Some(0.5);
    e.sensors.force.noise_std = 0.05;
    e.sensors.force.tone_hz = Some(1234.5);
    e.sensors.force.tone_amplitude = 0.5;
    let r = gdamp::sim::simulate(&e, &Default::default()).unwrap();
    let rec = r.shaker.as_ref().unwrap();
    let truth = rec.truth.as_ref().unwrap();
    let measured = gdamp::power::measure_shaker_record(rec, &e).unwrap();
    let rel = (measured.power_w - truth.power_w).abs() / truth.power_w;
    eprintln!(
        "truth {} W, measured {} W ({rel:.2e})",
        truth.power_w, measured.power_w
    );
    assert!(
        rel < 0.02,
        "truth {} vs measured {}",
        truth.power_w,
        measured.power_w
    );
    // Without the corrections the lag alone biases the estimate.
    let mut naive = e.clone();
    naive.sensors.accel.lag_s = 0.0;
    naive.sensors.accel.highpass_hz = None;
    let biased = gdamp::power::measure_shaker_record(rec, &naive).unwrap();
    assert!(
        (biased.power_w - truth.power_w).abs() > 3.0 * (measured.power_w - truth.power_w).abs()
    );
}
