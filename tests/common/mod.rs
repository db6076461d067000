//! Helpers shared by the shaker-diagnosis tests (`mod common;` in each).
#![allow(dead_code)] // each test file uses its own subset

use gdamp::config::Experiment;
use gdamp::diagnose::shaker::{Recording, ShakerDiagnosis};

/// A simulated recording of `e` with arrangement seed `seed`.
pub fn record(e: &Experiment, seed: u64, name: &str) -> Recording {
    Recording::simulate(e, seed, name).unwrap()
}

/// The empty enclosure through the same sensor chain.
pub fn empty_record(e: &Experiment, seed: u64) -> Recording {
    let mut e = e.clone();
    e.particles.n = 0;
    record(&e, seed, "empty")
}

/// A diagnosis in a few lines, for failure messages.
pub fn show(d: &ShakerDiagnosis) -> String {
    let mut s = format!(
        "cause {} ambiguous {:?}; baseline p {:.2e} shape {:.2e}; held-out ratio {:.2}\n",
        d.cause, d.ambiguous_with, d.baseline.p_value, d.baseline.shape_p_value, d.gain.ratio
    );
    for c in &d.candidates {
        s += &format!(
            "  {} {:?} +- {:?} dBIC {:.1} p {:.2e} shape {:.2e}\n",
            c.name, c.params, c.stderr, c.delta_bic, c.p_value, c.shape_p_value
        );
    }
    for r in &d.recordings {
        s += &format!(
            "  {} P {:.5} -> {:.5} truth {:?} model {:?} extended {:?}\n",
            r.name,
            r.power_uncorrected_w,
            r.power_corrected_w,
            r.power_truth_w,
            r.model_power_w,
            r.extended_model_power_w
        );
    }
    s
}

/// The cause and the names explaining the data as well.
pub fn named(d: &ShakerDiagnosis) -> Vec<&str> {
    std::iter::once(d.cause.as_str())
        .chain(d.ambiguous_with.iter().map(String::as_str))
        .collect()
}

/// One line of the summary: planted, fitted +- stderr, z, power before and
/// after against the truth (%), held-out ratio.
pub fn summary(label: &str, d: &ShakerDiagnosis, name: &str, key: &str, truth: f64) -> String {
    let r = &d.recordings[0];
    let t = r.power_truth_w.unwrap();
    let (v, s) = d
        .candidates
        .iter()
        .find(|c| c.name == name)
        .map(|c| (c.params[key], c.stderr[key]))
        .unwrap_or((f64::NAN, f64::NAN));
    format!(
        "SUMMARY {label}: cause {} ambiguous {:?}; {key} planted {truth:.4e} fitted {v:.4e} +- {s:.2e} z {:+.2}; power {:+.2} % -> {:+.2} %; held-out ratio {:.2}",
        d.cause,
        d.ambiguous_with,
        (v - truth) / s,
        100.0 * (r.power_uncorrected_w - t) / t,
        100.0 * (r.power_corrected_w - t) / t,
        d.gain.ratio
    )
}

/// Checks the named cause, the recovered size and the corrected power.
pub fn check(
    label: &str,
    d: &ShakerDiagnosis,
    name: &str,
    key: &str,
    truth: f64,
    power_biased: bool,
) {
    let out = show(d);
    eprintln!("{label}: planted {name} {key} = {truth:.5e}\n{out}");
    eprintln!("{}", summary(label, d, name, key, truth));
    assert_eq!(d.cause, name, "{out}");
    let c = d.candidates.iter().find(|c| c.name == name).unwrap();
    let (v, s) = (c.params[key], c.stderr[key]);
    assert!(
        (v - truth).abs() < 3.0 * s,
        "{name}: {v} +- {s} vs planted {truth}\n{out}"
    );
    let r = &d.recordings[0];
    let t = r.power_truth_w.unwrap();
    let (before, after) = (
        (r.power_uncorrected_w - t) / t,
        (r.power_corrected_w - t) / t,
    );
    assert!(
        after.abs() < 0.01,
        "{name}: corrected power off by {after:.4}\n{out}"
    );
    if power_biased {
        assert!(
            before.abs() > 2.0 * after.abs(),
            "{name}: {before} -> {after}"
        );
    }
    assert!(
        d.gain.ratio > 1.0,
        "{name}: held-out ratio {}",
        d.gain.ratio
    );
}
