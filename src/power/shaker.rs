//! Measuring a simulated shaker recording as a user would measure a real one.

use super::{estimate_power, PowerOptions, PowerReport, Signal};
use crate::config::Experiment;
use crate::error::{Error, Result};
use crate::sim::ShakerRecord;

/// Runs the estimator on a simulated recording of experiment `exp`, with the
/// drive frequency found from the accelerometer (the nominal one as a hint),
/// the enclosure mass subtracted and the known sensor lag and high-pass undone.
pub fn measure_shaker_record(rec: &ShakerRecord, exp: &Experiment) -> Result<PowerReport> {
    let d = exp
        .drive
        .as_ref()
        .ok_or_else(|| Error::param("drive", "not a driven experiment"))?;
    if rec.t_s.len() < 2 {
        return Err(Error::invalid("recording has fewer than two samples"));
    }
    let dt = 1.0 / exp.run.sample_hz;
    let force = Signal::new(rec.t_s[0], dt, rec.force_n.clone());
    let accel = Signal::new(rec.t_s[0], dt, rec.accel_m_s2.clone());
    let opts = PowerOptions {
        drive_hint_hz: Some(d.freq_hz),
        particle_mass_kg: Some(exp.particles.mass_kg * exp.particles.n as f64),
        enclosure_mass_kg: d.enclosure_mass_kg,
        lag_s: exp.sensors.accel.lag_s - exp.sensors.force.lag_s,
        accel_highpass_hz: exp.sensors.accel.highpass_hz,
        ..PowerOptions::default()
    };
    estimate_power(&force, &accel, &opts)
}
