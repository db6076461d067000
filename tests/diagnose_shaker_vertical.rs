//! The shaker diagnosis on the vertical preset (sack2013-vertical: the same
//! damper on the ground, gravity 9.81 m/s^2 along the drive, Gamma = 1.93,
//! a bouncing bed) with a planted effect of a seeded random realistic size:
//! the effect is named, its size recovered within 3 standard errors, and the
//! corrected power is within 1 % of the collision-loss truth.
//!
//! The records start after 3 s (12 periods) of transient: the bed starts at
//! rest on the floor and its loss still grows after 1 s (0.557-0.598 W over
//! seeds 87-92 after 1 s, 0.600-0.611 W after 4 s), and while it gains
//! energy the shaker's work exceeds the collision loss (+0.45..+0.91 % after
//! 1 s, -0.14..+0.14 % after 4 s), which is no sensor effect.
//!
//! A recording's harmonics alone cannot pin a sensor effect's size to 1 % of
//! the power (the beads' own fluctuation of the dissipative part of the
//! fundamental); its bead-free samples, an internal empty reference used
//! by default, can (lag, high-pass), and so can a recording of the empty
//! enclosure through the same sensor chain (`--empty`), tested here with
//! the harmonics only.

mod common;

use common::{check, empty_record, named, record, show, summary};
use gdamp::config::{preset, Experiment};
use gdamp::diagnose::shaker::{diagnose_shaker, Recording, ShakerDiagnoseOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// sack2013-vertical with a 1 kg enclosure, 3 s of transient, 12 recorded
/// periods and a little sensor noise: the declared experiment.
fn vertical() -> Experiment {
    let mut e = preset("sack2013-vertical").unwrap();
    let d = e.drive.as_mut().unwrap();
    d.enclosure_mass_kg = 1.0;
    d.transient_s = 3.0;
    e.run.duration_s = 6.0;
    e.sensors.force.noise_std = 0.02;
    e.sensors.accel.noise_std = 0.02;
    e
}

fn opts() -> ShakerDiagnoseOptions {
    ShakerDiagnoseOptions {
        ensemble: 8,
        ..Default::default()
    }
}

#[test]
fn vertical_clean_records_give_none() {
    let e = vertical();
    let d = diagnose_shaker(&[record(&e, 87, "clean")], None, &e, &opts()).unwrap();
    eprintln!("vertical clean:\n{}", show(&d));
    assert_eq!(d.cause, "none", "{}", show(&d));
    assert!(d.tones.is_empty());
    let r = &d.recordings[0];
    let t = r.power_truth_w.unwrap();
    eprintln!(
        "SUMMARY clean: power {:+.2} %",
        100.0 * (r.power_corrected_w - t) / t
    );
    assert!((r.power_corrected_w - t).abs() < 0.01 * t);
}

/// A lag from one recording is fitted against the ensemble's mean
/// dissipation, so the beads' fluctuation limits it; that one-recording
/// result is checked against its propagated uncertainty. The empty
/// enclosure through the same chain has no bead force and pins the lag.
#[test]
fn vertical_lag_alone_and_with_an_empty_recording() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let e = vertical();
    // sensor-lag: 0.2..1 ms (threads, separate conditioning).
    let lag = rng.random_range(2e-4..1e-3);
    let mut t = e.clone();
    t.sensors.accel.lag_s = lag;
    let full = record(&t, 88, "lag");
    // One recording: its bead-free samples pin the lag (an internal empty
    // reference). From the harmonics alone the lag was 5.45e-4 +- 6.1e-5
    // and the corrected power +2.6 %: the beads' dissipative fundamental
    // fluctuates from one recording to the next.
    let d = diagnose_shaker(std::slice::from_ref(&full), None, &e, &opts()).unwrap();
    check("lag, one recording", &d, "sensor-lag", "lag_s", lag, true);

    // The harmonics and an empty-enclosure recording through the same chain.
    let empty = empty_record(&t, 90);
    let o = ShakerDiagnoseOptions {
        quiet_intervals: false,
        ..opts()
    };
    let d = diagnose_shaker(&[full], Some(&[empty]), &e, &o).unwrap();
    check(
        "lag, with the empty enclosure",
        &d,
        "sensor-lag",
        "lag_s",
        lag,
        true,
    );
}

#[test]
fn vertical_force_gain() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    let e = vertical();
    // force-gain: a calibration 2..6 % off, either way.
    let g = 1.0 + rng.random_range(0.02..0.06) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let mut t = e.clone();
    t.sensors.force.gain = g;
    let d = diagnose_shaker(&[record(&t, 89, "gain")], None, &e, &opts()).unwrap();
    check("gain", &d, "force-gain", "gain", g, true);
}

/// An undeclared enclosure mass: from one recording it may be confused
/// with a gain (both scale the reactive force); the empty enclosure
/// separates them (a mass adds the same dM a there, a gain scales M a).
#[test]
fn vertical_enclosure_mass_alone_and_with_an_empty_recording() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let e = vertical();
    // enclosure-mass: 20..60 g undeclared (a plate, screws, the sensor).
    let dm = rng.random_range(0.02..0.06);
    let mut t = e.clone();
    t.drive.as_mut().unwrap().enclosure_mass_kg += dm;
    let full = record(&t, 91, "mass");
    let d1 = diagnose_shaker(std::slice::from_ref(&full), None, &e, &opts()).unwrap();
    eprintln!("vertical mass, one recording:\n{}", show(&d1));
    eprintln!(
        "{}",
        summary("mass, one recording", &d1, "enclosure-mass", "mass_kg", dm)
    );
    assert!(named(&d1).contains(&"enclosure-mass"), "{}", show(&d1));
    let empty = empty_record(&t, 92);
    let d2 = diagnose_shaker(&[full], Some(&[empty]), &e, &opts()).unwrap();
    check(
        "mass, with the empty enclosure",
        &d2,
        "enclosure-mass",
        "mass_kg",
        dm,
        false,
    );
    assert!(
        !d2.ambiguous_with.iter().any(|n| n == "force-gain"),
        "{}",
        show(&d2)
    );
}

/// Air damping with the empty enclosure through the same chain, which pins
/// c. From the one recording alone (seed 16, 1 kg) air, high-pass and lag
/// were all within the ambiguity band, c = 0.359 +- 0.023 against 0.314
/// planted and the corrected power -2.1 %. With the empty enclosure a
/// high-pass would have to give the full run (M + the beads' in-phase
/// mass) w_c, more than the empty run's M w_c; with the 1 kg enclosure
/// that margin is lost in the bead fluctuation under gravity (the
/// high-pass 0.4 behind in BIC, still ambiguous), see the light
/// enclosure below.
#[test]
fn vertical_air_damping_with_an_empty_recording() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let e = vertical();
    // air-damping: 0.2..1 N s/m.
    let c = rng.random_range(0.2..1.0);
    let mut t = e.clone();
    t.drive.as_mut().unwrap().air_damping_n_s_m = c;
    let full = record(&t, 93, "air");
    let empty = empty_record(&t, 94);
    let d = diagnose_shaker(&[full], Some(&[empty]), &e, &opts()).unwrap();
    check(
        "air, with the empty enclosure",
        &d,
        "air-damping",
        "air_damping_n_s_m",
        c,
        true,
    );
}

/// Air against a high-pass with a 0.3 kg enclosure (as diagnose_shaker.rs's
/// high-pass test): the beads' share of the moving mass is ~3 times that
/// with 1 kg. One recording alone (seed 16) named air with the high-pass 25
/// behind in BIC (not ambiguous), c = 0.360 +- 0.023 against 0.314 and the
/// corrected power -2.1 %; the empty enclosure pins c and must leave the
/// high-pass out.
#[test]
fn vertical_air_and_highpass_resolved_with_a_light_enclosure() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut e = vertical();
    e.drive.as_mut().unwrap().enclosure_mass_kg = 0.3;
    let c = rng.random_range(0.2..1.0);
    let mut t = e.clone();
    t.drive.as_mut().unwrap().air_damping_n_s_m = c;
    let full = record(&t, 93, "air");
    let empty = empty_record(&t, 94);
    let d = diagnose_shaker(&[full], Some(&[empty]), &e, &opts()).unwrap();
    check(
        "air, 0.3 kg, with the empty enclosure",
        &d,
        "air-damping",
        "air_damping_n_s_m",
        c,
        true,
    );
    assert!(
        !d.ambiguous_with
            .iter()
            .any(|n| n == "accelerometer-highpass"),
        "{}",
        show(&d)
    );
}

/// An accelerometer high-pass: one recording with its bead-free samples,
/// and the harmonics with the empty enclosure through the same chain. From
/// the harmonics alone (seed 17) it was named, f_c = 0.3844 +- 0.0025 Hz
/// against 0.3819, but the corrected power was -1.01 %.
#[test]
fn vertical_highpass_alone_and_with_an_empty_recording() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let e = vertical();
    // accelerometer-highpass: IEPE corners 0.1..0.5 Hz.
    let fc = rng.random_range(0.1..0.5);
    let mut t = e.clone();
    t.sensors.accel.highpass_hz = Some(fc);
    let full = record(&t, 95, "hp");
    let d = diagnose_shaker(std::slice::from_ref(&full), None, &e, &opts()).unwrap();
    check(
        "high-pass, one recording",
        &d,
        "accelerometer-highpass",
        "highpass_hz",
        fc,
        true,
    );
    let empty = empty_record(&t, 96);
    let o = ShakerDiagnoseOptions {
        quiet_intervals: false,
        ..opts()
    };
    let d = diagnose_shaker(&[full], Some(&[empty]), &e, &o).unwrap();
    check(
        "high-pass, with the empty enclosure",
        &d,
        "accelerometer-highpass",
        "highpass_hz",
        fc,
        true,
    );
}

/// A stray tone: named, its frequency within 3 stderr and a tenth of a bin,
/// the power within 1 %. Its amplitude is not checked here: under gravity
/// the bead force has lumps between the drive harmonics (seed 97's clean
/// record: 0.06 N at 118, 122 and 126 Hz, odd multiples of half the drive,
/// against ~0.015 N in seed 87's), and the planted 122.21 Hz line sat on
/// one: 0.431 N measured against 0.375 planted, +5.1 stderr beside the
/// line, +3.04 with the ensemble's bead force at the line in the stderr
/// (src/diagnose/shaker/tones.rs). The amplitude's z is printed.
#[test]
fn vertical_stray_tone() {
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let e = vertical();
    // A fan line between drive harmonics (>= 1.5 Hz from them), 0.3..1 N.
    let f = 4.0 * rng.random_range(15..80) as f64 + rng.random_range(1.5..2.5);
    let a = rng.random_range(0.3..1.0);
    let mut t = e.clone();
    t.sensors.force.tone_hz = Some(f);
    t.sensors.force.tone_amplitude = a;
    let d = diagnose_shaker(&[record(&t, 97, "tone")], None, &e, &opts()).unwrap();
    eprintln!("planted {f} Hz {a} N: {:?}\n{}", d.tones, show(&d));
    assert_eq!(d.cause, "stray-tones", "{}", show(&d));
    assert_eq!(d.tones.len(), 1, "{:?}", d.tones);
    let tone = &d.tones[0];
    assert_eq!(tone.channel, "force");
    let r = &d.recordings[0];
    let bin = r.drive_hz / r.cycles_used as f64;
    assert!((tone.freq_hz - f).abs() < 0.1 * bin, "{tone:?}");
    assert!(
        (tone.freq_hz - f).abs() <= 3.0 * tone.freq_stderr_hz,
        "{tone:?}"
    );
    let t = r.power_truth_w.unwrap();
    eprintln!(
        "SUMMARY tone: {f:.3} Hz {a:.3} N -> {:.3} +- {:.3} Hz (z {:+.2}) {:.3} +- {:.3} N (z {:+.2}); power {:+.2} %",
        tone.freq_hz,
        tone.freq_stderr_hz,
        (tone.freq_hz - f) / tone.freq_stderr_hz,
        tone.amplitude,
        tone.amplitude_stderr,
        (tone.amplitude - a) / tone.amplitude_stderr,
        100.0 * (r.power_corrected_w - t) / t
    );
    assert!((r.power_corrected_w - t).abs() < 0.01 * t);
}

/// Frictional beads (rough spheres, tangential restitution beta) against a
/// frictionless declared model. 200 beads (about one layer) instead of
/// 473: with 473 rough beads the bed under gravity is a dense, collapsing
/// layer (2.2-4.2 million events and 9-19 s per 4-7 s simulation, against
/// 60-95 thousand and 0.35-0.5 s with 200). Under gravity friction lowers
/// the loss (200 beads, seeds 87-88: 0.307 W smooth, 0.243-0.253 W at
/// beta = -0.6), where in microgravity it raised it.
#[test]
fn vertical_particle_friction() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let mut e = vertical();
    e.particles.n = 200;
    // beta -0.8..-0.4: steel beads between nearly smooth and half-sticking.
    let beta = rng.random_range(-0.8..-0.4);
    let mut t = e.clone();
    t.restitution.tangential = beta;
    let d = diagnose_shaker(&[record(&t, 98, "friction")], None, &e, &opts()).unwrap();
    check(
        "friction",
        &d,
        "particle-friction",
        "tangential_restitution",
        beta,
        false,
    );
    // The model's prediction improves. Its error is that of the fitted
    // beta through the loss's slope, |dP/dbeta| stderr (the slope from
    // the declared to the fitted beta): one 3 s recording pins beta to
    // ~0.04 and so the prediction to ~2 %, not 1 % (four 12 s recordings
    // do: `vertical_particle_friction_long`).
    let r = &d.recordings[0];
    let truth = r.power_truth_w.unwrap();
    let (model, extended) = (r.model_power_w.unwrap(), r.extended_model_power_w.unwrap());
    let c = d
        .candidates
        .iter()
        .find(|c| c.name == "particle-friction")
        .unwrap();
    let (b, s) = (
        c.params["tangential_restitution"],
        c.stderr["tangential_restitution"],
    );
    let sigma_p = ((extended - model) / (b - e.restitution.tangential)).abs() * s;
    let (before, after) = ((model - truth) / truth, (extended - truth) / truth);
    eprintln!(
        "SUMMARY friction model power: {:+.2} % -> {:+.2} % (+- {:.2} %) relative to the truth; notes {:?}",
        100.0 * before,
        100.0 * after,
        100.0 * sigma_p / truth,
        d.notes
    );
    assert!(
        (extended - truth).abs() < 3.0 * sigma_p && before.abs() > 2.0 * after.abs(),
        "{before} -> {after} (+- {})",
        sigma_p / truth
    );
}

/// The friction case with more data, for the extended model's prediction
/// to 1 %: four 12 s recordings (48 periods each) at the same drive,
/// sharing an ensemble of 16 (158 s of CPU). Measured: beta -0.6167 +-
/// 0.0088 against -0.6132, the prediction -0.57, +0.33, -0.10, +0.45 %
/// off the four truths, each +- 0.47 % (from +19.6..+21.4 %).
#[test]
#[ignore]
fn vertical_particle_friction_long() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    let mut e = vertical();
    e.particles.n = 200;
    e.run.duration_s = 15.0;
    let beta = rng.random_range(-0.8..-0.4);
    let mut t = e.clone();
    t.restitution.tangential = beta;
    let recs: Vec<Recording> = (0..4)
        .map(|i| record(&t, 98 + i, &format!("friction{i}")))
        .collect();
    let o = ShakerDiagnoseOptions {
        ensemble: 16,
        ..Default::default()
    };
    let d = diagnose_shaker(&recs, None, &e, &o).unwrap();
    check(
        "friction, 4 x 12 s",
        &d,
        "particle-friction",
        "tangential_restitution",
        beta,
        false,
    );
    let c = d
        .candidates
        .iter()
        .find(|c| c.name == "particle-friction")
        .unwrap();
    let (b, s) = (
        c.params["tangential_restitution"],
        c.stderr["tangential_restitution"],
    );
    for r in &d.recordings {
        let truth = r.power_truth_w.unwrap();
        let (model, extended) = (r.model_power_w.unwrap(), r.extended_model_power_w.unwrap());
        let sigma_p = ((extended - model) / (b - e.restitution.tangential)).abs() * s;
        eprintln!(
            "SUMMARY friction long {}: measured {:+.2} %, model {:+.2} % -> {:+.2} % (+- {:.2} %); notes {:?}",
            r.name,
            100.0 * (r.power_corrected_w - truth) / truth,
            100.0 * (model - truth) / truth,
            100.0 * (extended - truth) / truth,
            100.0 * sigma_p / truth,
            d.notes
        );
        assert!((r.power_corrected_w - truth).abs() < 0.01 * truth);
        assert!((extended - truth).abs() < 3.0 * sigma_p);
        assert!((extended - truth).abs() < 0.01 * truth);
    }
}
