//! Scratch: plants one effect and prints the diagnosis.
use gdamp::config::preset;
use gdamp::diagnose::shaker::{diagnose_shaker, Recording, ShakerDiagnoseOptions};
use gdamp::power::Signal;

fn rec(e: &gdamp::config::Experiment, name: &str) -> Recording {
    let run = gdamp::sim::simulate(e, &Default::default()).unwrap();
    let s = run.shaker.unwrap();
    let dt = 1.0 / e.run.sample_hz;
    Recording {
        name: name.into(),
        force: Signal::new(s.t_s[0], dt, s.force_n.clone()),
        accel: Signal::new(s.t_s[0], dt, s.accel_m_s2.clone()),
        drive_hint_hz: None,
        amplitude_hint_m: None,
        truth_power_w: s.truth.map(|t| t.power_w),
    }
}

fn main() {
    let which = std::env::args().nth(1).unwrap_or_default();
    let mut decl = preset("sack2013").unwrap();
    decl.run.duration_s = 5.0;
    decl.drive.as_mut().unwrap().enclosure_mass_kg = 1.0;
    decl.sensors.force.noise_std = 0.02;
    decl.sensors.accel.noise_std = 0.02;
    let mut truth = decl.clone();
    truth.run.seed = 77;
    match which.as_str() {
        "lag" => truth.sensors.accel.lag_s = 3e-4,
        "hp" => truth.sensors.accel.highpass_hz = Some(0.3),
        "mass" => truth.drive.as_mut().unwrap().enclosure_mass_kg = 1.03,
        "air" => truth.drive.as_mut().unwrap().air_damping_n_s_m = 0.5,
        "gain" => truth.sensors.force.gain = 1.03,
        "tone" => {
            truth.sensors.force.tone_hz = Some(125.9);
            truth.sensors.force.tone_amplitude = 0.3
        }
        "friction" => truth.restitution.tangential = 0.4,
        _ => {}
    }
    let t0 = std::time::Instant::now();
    let r = rec(&truth, "m");
    let opts = ShakerDiagnoseOptions {
        ensemble: 8,
        ..Default::default()
    };
    let d = diagnose_shaker(&[r], None, &decl, &opts).unwrap();
    let mut v = serde_json::to_value(&d).unwrap();
    v["discrepancies"] = serde_json::Value::Null;
    println!("{}", serde_json::to_string_pretty(&v).unwrap());
    eprintln!("{:.1} s", t0.elapsed().as_secs_f64());
}
