//! The seeds' closed-form design formulas (`gdamp predict`).
//!
//! | function | formula | source |
//! |---|---|---|
//! | [`l_opt_m`] | L_opt = pi Delta0 sqrt(M / (M + N m)) + sigma_layer | seed 000 Eq. 17 |
//! | [`gamma_opt`] | Gamma_opt = w^2 h / (g pi), h = L (1 - nu / nu_max) | seed 001 Eqs. 9-11 |
//! | [`a_crit_m`] | A_crit = L_g / pi | seed 004 Eq. 13 |
//! | [`e_max_j`] | E_max = 4 m_p X^2 w^2 = 4 m_p (Gamma g / w)^2 | seed 001 Eq. 7, seed 004 Eq. 12 |
//! | [`system_hz`] | f = f0 sqrt(M / (M + N m)) = sqrt(k / (M + N m)) / 2 pi | seed 000 |
//!
//! All inputs and outputs are SI; w = 2 pi f.
//!
//! **Collected-layer thickness.** Without a given sigma_layer, [`layer_m`]
//! estimates it as the beads' volume N pi sigma^3 / 6 packed at a volume
//! fraction phi (default 0.64, random close packing) over the box
//! cross-section W H. For the seed-000 box (37 beads of 10 mm in 52 x 52 mm)
//! that gives 11.2 mm, about one bead layer, while the seed's 311 mm implies
//! 19.7 mm (two layers): the estimate is a lower bound for beads that cannot
//! fill a cross-section only a few diameters wide.
//!
//! **Packing in seed 001 Table 3.** `cp` is nu_max = 0.64 and `lp` 0.55 (the
//! seed's nominal values). With nu = 0.466 exactly those give 5.57 / 22.29 /
//! 89.16 and 3.13 / 12.52 / 50.08 at 20 / 40 / 80 Hz for L = 40 mm, g =
//! 9.81 m/s^2, so the printed 89.0 and 49.9 are not reproduced to rounding.
//! The whole table (5.6 / 22.3 / 89.0, 3.1 / 12.5 / 49.9) is reproduced by
//! nu = 0.4663 with 0.64 and 0.55, or equally by nu = 0.466 with
//! nu_max = 0.6397 (CP) and 0.5496 (LP): the table's fill ratio is rounded.
//! (The fill ratio computed from Table 2, 1659 beads of 3 mm in a 40 x 40 mm
//! cylinder, is 0.4666, which does not reproduce it either.)
//!
//! ```
//! use gdamp::predict::*;
//! let l = l_opt_m(&LOptInput { amplitude_m: 0.1075, box_mass_kg: 0.434,
//!     particle_mass_kg: 0.00404, n_particles: 37, layer_m: 0.0197 }).unwrap();
//! assert!((l - 0.311).abs() < 0.0005);
//! ```

use crate::error::{Error, Result};
use std::f64::consts::PI;

/// Standard gravity used by default (m/s^2), as in the seeds.
pub const G_M_S2: f64 = 9.81;
/// Random close packing fraction ("CP", seed 001).
pub const NU_MAX_CP: f64 = 0.64;
/// Random loose packing fraction ("LP", seed 001: about 0.55).
pub const NU_MAX_LP: f64 = 0.55;

fn positive(key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::param(
            key,
            format!("must be a positive number, got {v}"),
        ))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(Error::param(
            key,
            format!("must be zero or positive, got {v}"),
        ))
    }
}

/// Inputs of [`l_opt_m`].
#[derive(Debug, Clone)]
pub struct LOptInput {
    /// Release amplitude Delta0 (m).
    pub amplitude_m: f64,
    /// Box (container) mass M (kg).
    pub box_mass_kg: f64,
    /// Mass of one bead m (kg).
    pub particle_mass_kg: f64,
    /// Number of beads N.
    pub n_particles: usize,
    /// Thickness of the collected layer sigma_layer (m).
    pub layer_m: f64,
}

/// Seed 000 Eq. 17: the optimal box length (m).
pub fn l_opt_m(i: &LOptInput) -> Result<f64> {
    let a = positive("amplitude-m", i.amplitude_m)?;
    let m = positive("box-mass-kg", i.box_mass_kg)?;
    let mp = non_negative("particle-mass-kg", i.particle_mass_kg)?;
    let layer = non_negative("layer-m", i.layer_m)?;
    Ok(PI * a * (m / (m + i.n_particles as f64 * mp)).sqrt() + layer)
}

/// Thickness (m) of N beads of diameter `diameter_m` packed at volume
/// fraction `packing` over a `width_m` x `height_m` cross-section.
pub fn layer_m(
    n_particles: usize,
    diameter_m: f64,
    width_m: f64,
    height_m: f64,
    packing: f64,
) -> Result<f64> {
    let d = positive("particle-diameter-m", diameter_m)?;
    let w = positive("box-width-m", width_m)?;
    let h = positive("box-height-m", height_m)?;
    let phi = positive("packing-fraction", packing)?;
    if phi > 0.75 {
        return Err(Error::param(
            "packing-fraction",
            format!("must be at most 0.74 (close packing of spheres), got {phi}"),
        ));
    }
    Ok(n_particles as f64 * PI * d.powi(3) / 6.0 / (phi * w * h))
}

/// Fill ratio nu = N (pi d^3 / 6) / V of N beads of diameter d in a volume V.
pub fn fill_ratio(n_particles: usize, diameter_m: f64, volume_m3: f64) -> Result<f64> {
    let d = positive("particle-diameter-m", diameter_m)?;
    let v = positive("enclosure-volume-m3", volume_m3)?;
    Ok(n_particles as f64 * PI * d.powi(3) / 6.0 / v)
}

/// Inputs of [`gamma_opt`].
#[derive(Debug, Clone)]
pub struct GammaOptInput {
    /// Drive frequency (Hz).
    pub freq_hz: f64,
    /// Enclosure length along the drive L (m).
    pub length_m: f64,
    /// Volume fill ratio nu.
    pub fill_ratio: f64,
    /// Maximum fill ratio nu_max ([`NU_MAX_CP`], [`NU_MAX_LP`] or another).
    pub nu_max: f64,
    /// Gravity (m/s^2).
    pub gravity_m_s2: f64,
}

/// Seed 001 Eqs. 9 and 11: the optimal dimensionless acceleration of the
/// bouncing bed, Gamma_opt = w^2 h / (g pi) with h = L (1 - nu / nu_max).
pub fn gamma_opt(i: &GammaOptInput) -> Result<f64> {
    let f = positive("freq-hz", i.freq_hz)?;
    let l = positive("length-m", i.length_m)?;
    let nu = positive("fill-ratio", i.fill_ratio)?;
    let nu_max = positive("packing", i.nu_max)?;
    let g = positive("gravity-m-s2", i.gravity_m_s2)?;
    if nu >= nu_max {
        return Err(Error::param(
            "fill-ratio",
            format!("nu = {nu} leaves no clearance: expected less than nu_max = {nu_max}"),
        ));
    }
    let w = 2.0 * PI * f;
    Ok(w * w * l * (1.0 - nu / nu_max) / (g * PI))
}

/// Seed 004 Eq. 13: the critical amplitude A_crit = L_g / pi (m).
pub fn a_crit_m(clearance_m: f64) -> Result<f64> {
    Ok(positive("clearance-m", clearance_m)? / PI)
}

/// Seed 001 Eq. 7 / seed 004 Eq. 12: the largest energy an ideal damper with
/// particle mass `particles_mass_kg` (all beads) can dissipate per cycle at
/// drive amplitude X and frequency f: E_max = 4 m_p X^2 w^2 (J).
pub fn e_max_j(particles_mass_kg: f64, amplitude_m: f64, freq_hz: f64) -> Result<f64> {
    let m = positive("particle mass", particles_mass_kg)?;
    let x = positive("amplitude-m", amplitude_m)?;
    let w = 2.0 * PI * positive("freq-hz", freq_hz)?;
    Ok(4.0 * m * x * x * w * w)
}

/// The drive amplitude X = Gamma g / w^2 (m) of a dimensionless acceleration Gamma.
pub fn amplitude_from_gamma_m(gamma: f64, freq_hz: f64, gravity_m_s2: f64) -> Result<f64> {
    let w = 2.0 * PI * positive("freq-hz", freq_hz)?;
    Ok(positive("gamma", gamma)? * positive("gravity-m-s2", gravity_m_s2)? / (w * w))
}

/// The loaded frequency f0 sqrt(M / (M + N m)) (Hz), the granulate moving with the box.
pub fn system_hz(
    unloaded_hz: f64,
    box_mass_kg: f64,
    particle_mass_kg: f64,
    n_particles: usize,
) -> Result<f64> {
    let f0 = positive("unloaded-hz", unloaded_hz)?;
    let m = positive("box-mass-kg", box_mass_kg)?;
    let mp = non_negative("particle-mass-kg", particle_mass_kg)?;
    Ok(f0 * (m / (m + n_particles as f64 * mp)).sqrt())
}
