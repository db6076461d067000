//! `gdamp demo`: the whole pipeline on data gdamp makes itself, with the
//! truth beside every measured figure.
//!
//! 1. **simulate** the bannerman2011 free-decay damper with one effect of the
//!    diagnose catalogue planted at a random realistic size (the ranges of
//!    `tests/diagnose.rs`), bead positions recorded;
//! 2. **render** the run as camera frames (`DIR/frames`);
//! 3. **track** the frames (`DIR/track/trajectory.csv`) and compare the
//!    tracked box position with the simulator's;
//! 4. **fit friction** (seed 000 Eq. 19) on the tracked record, against the
//!    same fit on the simulator's own trajectory, and **diagnose** it, which
//!    should name the planted effect and recover its size;
//! 5. a **shaker amplitude scan** of sack2013: power and efficiency of each
//!    recording from its force and acceleration, against the collision
//!    losses, and the efficiency peak against seed 004 Eq. 13's A_crit.
//!
//! A planted timing error is a camera whose true frame rate differs from the
//! nominal one: the frames are rendered at the true rate and tracked with
//! the nominal rate `fps / frame_rate_ratio`, so that the record's time is
//! `frame_rate_ratio` times the true time (the catalogue's convention).
//!
//! The frame rate matters: diagnose compares a record with simulations
//! sampled like it, and below about 500 frames per second a clean
//! bannerman2011 record already differs from its ensemble (its rest offset
//! is resolved too coarsely), so the demo renders at 500 fps. The image
//! scale (0.5 mm per pixel, beads of 10 px radius) keeps the frames small
//! while the box is still tracked to about a micrometre.

use crate::config::{preset, Experiment};
use crate::diagnose::catalogue::{Effect, CATALOGUE};
use crate::diagnose::{diagnose, DiagnoseOptions};
use crate::error::{Error, Result};
use crate::friction::{fit_friction, read_decay, DecayRecord, FrictionOptions};
use crate::render::frames::{render_run, RenderOptions};
use crate::sim::{simulate, write_run, SimOptions};
use crate::track::frames_io::Camera;
use crate::track::link::LinkOptions;
use crate::track::walls::BoxOptions;
use crate::track::{track_frames, HoughOptions, TrackOptions};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of [`run_demo`].
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Output folder (everything is written below it).
    pub out_dir: PathBuf,
    /// The effect to plant; `None`: one picked at random with `seed`.
    pub effect: Option<Effect>,
    /// Seed of the pick, of the effect's size and of the bead arrangement.
    pub seed: u64,
    /// Camera frame rate (frames per second).
    pub fps: f64,
    /// Image scale (metres per pixel).
    pub scale_m_per_px: f64,
    /// Length of the free-decay run (s).
    pub duration_s: f64,
    /// Diagnose's ensemble size (bead arrangements per evaluation).
    pub ensemble: usize,
    /// Drive amplitudes of the shaker scan (m).
    pub scan_amplitudes_m: Vec<f64>,
    /// Length of each shaker recording, its 2 s transient included (s).
    pub scan_duration_s: f64,
    /// Progress bars on stderr.
    pub progress: bool,
    /// Print each stage's summary line on stdout as it finishes.
    pub echo: bool,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            out_dir: PathBuf::from("out/demo"),
            effect: None,
            seed: 1,
            fps: 500.0,
            scale_m_per_px: 5e-4,
            duration_s: 10.0,
            ensemble: DiagnoseOptions::default().ensemble,
            // 10 mm to 60 mm in 5 mm steps: Gamma 0.6 to 3.9 at 4 Hz.
            scan_amplitudes_m: (0..11).map(|i| 0.01 + 0.005 * i as f64).collect(),
            scan_duration_s: 3.0,
            progress: false,
            echo: false,
        }
    }
}

/// Stage 1: the planted effect and the simulation.
#[derive(Debug, Clone, Serialize)]
pub struct SimulateStage {
    /// Catalogue name of the planted effect.
    pub effect: String,
    /// Its parameters (natural units, names as diagnose reports them).
    pub params_truth: BTreeMap<String, f64>,
    /// `gdamp simulate` flags that plant it.
    pub flags: String,
    /// Collision events simulated.
    pub events: u64,
    /// Output folder (run.json, trajectory.csv, particles.csv).
    pub dir: PathBuf,
    /// Wall time of the stage (s).
    pub wall_s: f64,
}

/// Stage 2: the frames.
#[derive(Debug, Clone, Serialize)]
pub struct RenderStage {
    /// Frames written.
    pub frames: usize,
    /// Frame width (px).
    pub width_px: usize,
    /// Frame height (px).
    pub height_px: usize,
    /// True frame rate (frames per second).
    pub fps: f64,
    /// Image scale (m per px).
    pub scale_m_per_px: f64,
    /// Bead radius as drawn (px).
    pub bead_radius_px: f64,
    /// Frame folder.
    pub dir: PathBuf,
    /// Wall time of the stage (s).
    pub wall_s: f64,
}

/// Stage 3: the tracked record against the simulator's.
#[derive(Debug, Clone, Serialize)]
pub struct TrackStage {
    /// Frames tracked.
    pub frames: usize,
    /// Frames in which the box was found.
    pub frames_with_box: usize,
    /// Bead detections in all frames.
    pub detections: usize,
    /// Nominal frame rate the record's time stamps use (frames per second).
    pub fps_nominal: f64,
    /// RMS of tracked minus true box position (m).
    pub box_rms_m: f64,
    /// The same in pixels.
    pub box_rms_px: f64,
    /// Largest |tracked - true| (m).
    pub box_max_m: f64,
    /// The tracked trajectory.
    pub trajectory: PathBuf,
    /// Tracked and true box position against time.
    pub plot: PathBuf,
    /// Wall time of the stage (s).
    pub wall_s: f64,
}

/// Stage 4a: the friction fit of the tracked record, against the same fit of the truth.
#[derive(Debug, Clone, Serialize)]
pub struct FrictionStage {
    /// Eq. 19 mu M_tot of the tracked record (N).
    pub mu_m_tot_n: f64,
    /// The same from the simulator's trajectory (N).
    pub mu_m_tot_n_truth: f64,
    /// Lowest-BIC model of the tracked record.
    pub best_model: String,
    /// Lowest-BIC model of the simulator's trajectory.
    pub best_model_truth: String,
    /// Data, models and residual.
    pub plot: PathBuf,
}

/// One fitted parameter against its planted value.
#[derive(Debug, Clone, Serialize)]
pub struct ParamCheck {
    /// Fitted value (natural units).
    pub fitted: f64,
    /// Its standard error.
    pub stderr: f64,
    /// The planted value.
    pub truth: f64,
}

/// Stage 4b: the diagnosis of the tracked record.
#[derive(Debug, Clone, Serialize)]
pub struct DiagnoseStage {
    /// The named cause (`none`, `unexplained` or a catalogue name).
    pub cause: String,
    /// The planted effect.
    pub planted: String,
    /// Whether they agree.
    pub correct: bool,
    /// Candidates reported as almost as good.
    pub ambiguous_with: Vec<String>,
    /// The extended model's parameters, with the truth where the named cause is the planted one.
    pub params: BTreeMap<String, ParamCheck>,
    /// Held-out error (RMS z) before the extension.
    pub heldout_error_before: Option<f64>,
    /// Held-out error after it.
    pub heldout_error_after: Option<f64>,
    /// after / before.
    pub gain_ratio: Option<f64>,
    /// Simulations run.
    pub simulations: usize,
    /// Diagnose's report folder.
    pub dir: PathBuf,
    /// Wall time of the stage (s).
    pub wall_s: f64,
}

/// One recording of the shaker scan.
#[derive(Debug, Clone, Serialize)]
pub struct ScanRow {
    /// Drive amplitude (m).
    pub amplitude_m: f64,
    /// Dimensionless acceleration A w^2 / g.
    pub gamma: f64,
    /// Efficiency from the force and acceleration records.
    pub efficiency_measured: Option<f64>,
    /// Efficiency from the collision losses.
    pub efficiency_truth: f64,
    /// Dissipated power from the records (W).
    pub power_measured_w: Option<f64>,
    /// Dissipated power from the collision losses (W).
    pub power_truth_w: f64,
}

/// Stage 5: the sack2013 shaker amplitude scan.
#[derive(Debug, Clone, Serialize)]
pub struct ScanStage {
    /// One row per amplitude.
    pub points: Vec<ScanRow>,
    /// Amplitude of the highest measured efficiency (m).
    pub peak_amplitude_m: Option<f64>,
    /// Amplitude of the highest true efficiency (m).
    pub peak_amplitude_truth_m: Option<f64>,
    /// Seed 004 Eq. 13: A_crit = L_g / pi with L_g the box length less the
    /// collected layer (close packing) (m).
    pub a_crit_predicted_m: Option<f64>,
    /// Largest |measured - true| efficiency over the scan.
    pub efficiency_max_error: Option<f64>,
    /// Scan folder (amplitude_scan.csv, amplitude_scan.png).
    pub dir: PathBuf,
    /// The efficiency curve.
    pub plot: PathBuf,
    /// Wall time of the stage (s).
    pub wall_s: f64,
}

/// What [`run_demo`] measured, stage by stage, with the truth.
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// Stage 1.
    pub simulate: SimulateStage,
    /// Stage 2.
    pub render: RenderStage,
    /// Stage 3.
    pub track: TrackStage,
    /// Stage 4a.
    pub friction: FrictionStage,
    /// Stage 4b.
    pub diagnose: DiagnoseStage,
    /// Stage 5.
    pub scan: ScanStage,
    /// One summary line per stage, as printed.
    pub summary: Vec<String>,
    /// `report.md`.
    pub report: PathBuf,
    /// Wall time of the whole demo (s).
    pub wall_s: f64,
}

/// Draws a planted effect and its size from `rng`, in the ranges of
/// `tests/diagnose.rs`; returns its parameters in natural units.
pub fn plant_effect(effect: Effect, exp: &Experiment, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let sign = |rng: &mut ChaCha8Rng| if rng.random::<bool>() { 1.0 } else { -1.0 };
    match effect {
        Effect::ViscousDamping => vec![rng.random_range(0.01..0.05)],
        Effect::ResidualGravity => {
            let g = rng.random_range(0.05..0.3);
            let angle: f64 = rng.random_range(-0.8..0.8);
            let s = sign(rng);
            vec![s * g * angle.cos(), g * angle.sin()]
        }
        Effect::SpringNonlinearity => {
            let s = sign(rng);
            vec![s * rng.random_range(50.0..150.0)]
        }
        Effect::VelocityDependentRestitution => vec![10f64.powf(rng.random_range(-1.3..-0.3))],
        Effect::ParticleFriction => vec![rng.random_range(-0.5..0.5)],
        Effect::MassError => {
            let mut f = || {
                let s = sign(rng);
                1.0 + s * rng.random_range(0.05..0.12)
            };
            let (fm, fp) = (f(), f());
            vec![exp.container.mass_kg * fm, exp.particles.mass_kg * fp]
        }
        Effect::TimingError => {
            let s = sign(rng);
            vec![1.0 + s * rng.random_range(0.01..0.03)]
        }
        Effect::Restitution => vec![exp.restitution.e_pp, exp.restitution.e_pw],
    }
}

/// Linear interpolation of (t, x) at `t` (clamped at the ends).
fn interp(t: &[f64], x: &[f64], at: f64) -> f64 {
    if at <= t[0] {
        return x[0];
    }
    let n = t.len();
    if at >= t[n - 1] {
        return x[n - 1];
    }
    let k = t.partition_point(|&v| v <= at) - 1;
    let f = (at - t[k]) / (t[k + 1] - t[k]);
    x[k] + f * (x[k + 1] - x[k])
}

fn secs(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

/// Runs the five stages into `opts.out_dir` and writes `report.md` there.
pub fn run_demo(opts: &DemoOptions) -> Result<DemoReport> {
    let started = Instant::now();
    if !(opts.fps.is_finite() && opts.fps > 0.0) {
        return Err(Error::param(
            "fps",
            format!("expected > 0, got {}", opts.fps),
        ));
    }
    if !(opts.duration_s.is_finite() && opts.duration_s > 0.0) {
        return Err(Error::param(
            "duration-s",
            format!("expected > 0 s, got {}", opts.duration_s),
        ));
    }
    let dir = &opts.out_dir;
    crate::io::create_dir(dir)?;
    let mut summary = Vec::new();
    let mut say = |line: String| {
        if opts.echo {
            println!("{line}");
        }
        summary.push(line);
    };

    // 1. simulate with a planted effect
    let t1 = Instant::now();
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let pick = CATALOGUE[rng.random_range(0..CATALOGUE.len())];
    let effect = opts.effect.unwrap_or(pick);
    let mut stated = preset("bannerman2011")?;
    stated.run.duration_s = opts.duration_s;
    let p_truth = plant_effect(effect, &stated, &mut rng);
    let mut planted = effect.apply(&stated, &p_truth);
    // an arrangement outside diagnose's ensembles (seeds 1000 + i)
    planted.run.seed = 5000 + opts.seed;
    let ratio = effect.time_scale(&p_truth);
    let params_truth: BTreeMap<String, f64> = effect
        .params(&stated)
        .iter()
        .zip(&p_truth)
        .map(|(s, &v)| (s.name.to_string(), v))
        .collect();
    let run = simulate(
        &planted,
        &SimOptions {
            record_particles: true,
            progress: opts.progress,
            ..Default::default()
        },
    )?;
    let sim_dir = dir.join("sim");
    write_run(&run, &planted, &sim_dir)?;
    let truth_t: Vec<f64> = run.trajectory.iter().map(|r| r.t_s).collect();
    let truth_x: Vec<f64> = run.trajectory.iter().map(|r| r.box_x_m).collect();
    let sim_stage = SimulateStage {
        effect: effect.name().into(),
        params_truth: params_truth.clone(),
        flags: effect.flags(&stated, &p_truth),
        events: run.summary.events,
        dir: sim_dir.clone(),
        wall_s: secs(t1),
    };
    say(format!(
        "1 simulate  bannerman2011, {:.0} s, planted {} ({}): {} events [{:.1} s]",
        opts.duration_s,
        sim_stage.effect,
        fmt_params(&params_truth),
        sim_stage.events,
        sim_stage.wall_s
    ));
    drop(run);

    // 2. render
    let t2 = Instant::now();
    let frames_dir = dir.join("frames");
    let r = render_run(
        &sim_dir,
        &frames_dir,
        &RenderOptions {
            fps: Some(opts.fps),
            scale_m_per_px: Some(opts.scale_m_per_px),
            progress: opts.progress,
            ..Default::default()
        },
    )?;
    let render_stage = RenderStage {
        frames: r.frames,
        width_px: r.width_px,
        height_px: r.height_px,
        fps: r.fps,
        scale_m_per_px: r.scale_m_per_px,
        bead_radius_px: r.bead_radius_px,
        dir: frames_dir.clone(),
        wall_s: secs(t2),
    };
    say(format!(
        "2 render    {} frames of {}x{} px at {} fps, {:.2} mm/px, bead radius {:.1} px [{:.1} s]",
        r.frames,
        r.width_px,
        r.height_px,
        r.fps,
        r.scale_m_per_px * 1e3,
        r.bead_radius_px,
        render_stage.wall_s
    ));

    // 3. track (with the camera's nominal frame rate)
    let t3 = Instant::now();
    let cam = Camera::read(&frames_dir.join("camera.toml"))?;
    let fps_nominal = r.fps / ratio;
    let mut hough = HoughOptions::range(cam.bead_radius_px, cam.bead_radius_px);
    hough.polarity = Some(cam.polarity);
    let track_dir = dir.join("track");
    let ts = track_frames(
        &frames_dir,
        &track_dir,
        &TrackOptions {
            hough,
            box_finder: Some(BoxOptions {
                polarity: cam.polarity,
                ..Default::default()
            }),
            link: LinkOptions {
                max_step_px: cam.bead_radius_px,
                max_gap_frames: 3,
            },
            fps: fps_nominal,
            scale_m_per_px: cam.scale_m_per_px,
            origin_px: (cam.origin_x_px, cam.origin_y_px),
            overlay_dir: None,
            threads: 0,
            chunk_frames: 64,
            progress: opts.progress,
        },
    )?;
    let traj_path = track_dir.join("trajectory.csv");
    let rec = read_decay(&traj_path, Some("box_x_m"))?;
    // frame k is at true time k / fps: the record's t_s / ratio
    let diffs: Vec<f64> = rec
        .t_s
        .iter()
        .zip(&rec.x_m)
        .map(|(&t, &x)| x - interp(&truth_t, &truth_x, t / ratio))
        .collect();
    if diffs.is_empty() {
        return Err(Error::file(
            &traj_path,
            "the tracker found no box in any frame",
        ));
    }
    let box_rms_m = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
    let box_max_m = diffs.iter().fold(0.0f64, |m, d| m.max(d.abs()));
    let box_plot = dir.join("box_track.png");
    plot_box(&box_plot, &rec, ratio, &truth_t, &truth_x, &diffs)?;
    let track_stage = TrackStage {
        frames: ts.frames,
        frames_with_box: ts.frames_with_box,
        detections: ts.detections,
        fps_nominal,
        box_rms_m,
        box_rms_px: box_rms_m / cam.scale_m_per_px,
        box_max_m,
        trajectory: traj_path.clone(),
        plot: box_plot,
        wall_s: secs(t3),
    };
    say(format!(
        "3 track     box in {}/{} frames, {} bead detections; box vs truth: RMS {:.2} um = {:.4} px, max {:.2} um [{:.1} s]",
        ts.frames_with_box,
        ts.frames,
        ts.detections,
        box_rms_m * 1e6,
        track_stage.box_rms_px,
        box_max_m * 1e6,
        track_stage.wall_s
    ));

    // 4a. friction: the tracked record against the simulator's own trajectory
    let mut fo = FrictionOptions::new(stated.spring_k_n_m());
    fo.total_mass_kg = Some(stated.total_mass_kg());
    let fit = fit_friction(&rec.t_s, &rec.x_m, &fo).map_err(|e| match e {
        Error::Invalid(m) => Error::file(&traj_path, m),
        other => other,
    })?;
    // the truth, stamped like the record (ratio * true time)
    let truth_stamped: Vec<f64> = truth_t.iter().map(|t| t * ratio).collect();
    let fit_truth = fit_friction(&truth_stamped, &truth_x, &fo)?;
    let friction_plot = dir.join("friction.png");
    crate::friction::plot::plot_fit(&friction_plot, &rec.t_s, &rec.x_m, &fit)?;
    let friction_stage = FrictionStage {
        mu_m_tot_n: fit.mu_m_tot_n,
        mu_m_tot_n_truth: fit_truth.mu_m_tot_n,
        best_model: fit.best_model.clone(),
        best_model_truth: fit_truth.best_model.clone(),
        plot: friction_plot,
    };
    say(format!(
        "4 friction  mu*M_tot (Eq. 19, n = {}) = {:.5} N (truth trajectory: {:.5} N); best model {} (truth: {})",
        fit.peak_index,
        fit.mu_m_tot_n,
        fit_truth.mu_m_tot_n,
        fit.best_model,
        fit_truth.best_model
    ));

    // 4b. diagnose against the stated experiment
    let t4 = Instant::now();
    let d = diagnose(
        &rec,
        &stated,
        &DiagnoseOptions {
            ensemble: opts.ensemble,
            progress: opts.progress,
            ..Default::default()
        },
    )?;
    let diag_dir = dir.join("diagnose");
    crate::diagnose::report::write_report(&d, &diag_dir, &traj_path)?;
    let mut checks = BTreeMap::new();
    if let Some(m) = &d.extended_model {
        for (k, &v) in &m.params {
            checks.insert(
                k.clone(),
                ParamCheck {
                    fitted: v,
                    stderr: m.stderr.get(k).copied().unwrap_or(f64::NAN),
                    truth: if d.cause == effect.name() {
                        params_truth.get(k).copied().unwrap_or(f64::NAN)
                    } else {
                        f64::NAN
                    },
                },
            );
        }
    }
    let diag_stage = DiagnoseStage {
        cause: d.cause.clone(),
        planted: effect.name().into(),
        correct: d.cause == effect.name(),
        ambiguous_with: d.ambiguous_with.clone(),
        params: checks,
        heldout_error_before: d.gain.as_ref().map(|g| g.heldout_error_before),
        heldout_error_after: d.gain.as_ref().map(|g| g.heldout_error_after),
        gain_ratio: d.gain.as_ref().map(|g| g.ratio),
        simulations: d.simulations,
        dir: diag_dir.clone(),
        wall_s: secs(t4),
    };
    let fitted: Vec<String> = diag_stage
        .params
        .iter()
        .map(|(k, c)| {
            if c.truth.is_finite() {
                format!(
                    "{k} = {:.5} +- {:.5} (truth {:.5}, {:+.1} se)",
                    c.fitted,
                    c.stderr,
                    c.truth,
                    (c.fitted - c.truth) / c.stderr
                )
            } else {
                format!("{k} = {:.5} +- {:.5}", c.fitted, c.stderr)
            }
        })
        .collect();
    say(format!(
        "4 diagnose  cause {} (planted {}: {}); {}; held-out error {} [{:.1} s, {} simulations]",
        diag_stage.cause,
        diag_stage.planted,
        if diag_stage.correct { "right" } else { "WRONG" },
        if fitted.is_empty() {
            "no extended model".to_string()
        } else {
            fitted.join(", ")
        },
        match (&d.gain, diag_stage.gain_ratio) {
            (Some(g), Some(r)) => format!(
                "{:.2} -> {:.2} (ratio {r:.3})",
                g.heldout_error_before, g.heldout_error_after
            ),
            _ => "-".into(),
        },
        diag_stage.wall_s,
        d.simulations
    ));

    // 5. the shaker scan
    let t5 = Instant::now();
    let mut shaker = preset("sack2013")?;
    shaker.run.duration_s = opts.scan_duration_s;
    if let Some(d) = &shaker.drive {
        // the estimator needs a few drive periods after the transient
        let need = d.transient_s + 4.0 / d.freq_hz;
        if opts.scan_duration_s.is_nan() || opts.scan_duration_s < need {
            return Err(Error::param(
                "scan-duration-s",
                format!(
                    "expected at least {need:.2} s (the {:.1} s transient and 4 drive periods), got {}",
                    d.transient_s, opts.scan_duration_s
                ),
            ));
        }
    }
    let measure = |rec: &crate::sim::ShakerRecord| -> Result<crate::sim::scan::Measured> {
        let r = crate::power::measure_shaker_record(rec, &shaker)?;
        Ok((r.power_w, r.efficiency))
    };
    let scan = crate::sim::scan::scan_amplitude(
        &shaker,
        &opts.scan_amplitudes_m,
        opts.progress,
        &measure,
    )?;
    let scan_dir = dir.join("scan");
    crate::sim::scan::write_amplitude_scan(&scan, &scan_dir)?;
    let points: Vec<ScanRow> = scan
        .points
        .iter()
        .map(|p| ScanRow {
            amplitude_m: p.amplitude_m,
            gamma: p.gamma,
            efficiency_measured: p.efficiency_measured,
            efficiency_truth: p.efficiency_truth,
            power_measured_w: p.power_measured_w,
            power_truth_w: p.power_truth_w,
        })
        .collect();
    let peak_measured = points
        .iter()
        .filter_map(|p| p.efficiency_measured.map(|e| (p.amplitude_m, e)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|p| p.0);
    let eff_err = points
        .iter()
        .filter_map(|p| {
            p.efficiency_measured
                .map(|e| (e - p.efficiency_truth).abs())
        })
        .reduce(f64::max);
    let pk = &shaker.particles;
    let a_crit = crate::predict::layer_m(
        pk.n,
        pk.diameter_m,
        shaker.container.width_m,
        shaker.container.height_m,
        crate::predict::NU_MAX_CP,
    )
    .and_then(|layer| crate::predict::a_crit_m(shaker.container.length_m - layer))
    .ok();
    let scan_stage = ScanStage {
        points,
        peak_amplitude_m: peak_measured,
        peak_amplitude_truth_m: scan.peak_amplitude_m,
        a_crit_predicted_m: a_crit,
        efficiency_max_error: eff_err,
        dir: scan_dir.clone(),
        plot: scan_dir.join("amplitude_scan.png"),
        wall_s: secs(t5),
    };
    let mm = |v: Option<f64>| v.map_or("-".into(), |a| format!("{:.1} mm", a * 1e3));
    say(format!(
        "5 shaker    sack2013, {} amplitudes: efficiency peaks at A = {} (truth {}, seed 004 Eq. 13 A_crit = {}); efficiency error at most {} [{:.1} s]",
        scan_stage.points.len(),
        mm(scan_stage.peak_amplitude_m),
        mm(scan_stage.peak_amplitude_truth_m),
        mm(scan_stage.a_crit_predicted_m),
        eff_err.map_or("-".into(), |e| format!("{e:.3}")),
        scan_stage.wall_s
    ));

    let report_path = dir.join("report.md");
    let mut rep = DemoReport {
        simulate: sim_stage,
        render: render_stage,
        track: track_stage,
        friction: friction_stage,
        diagnose: diag_stage,
        scan: scan_stage,
        summary,
        report: report_path.clone(),
        wall_s: 0.0,
    };
    rep.wall_s = secs(started);
    crate::io::write_atomic(&report_path, markdown(&rep, dir).as_bytes())?;
    Ok(rep)
}

fn fmt_params(p: &BTreeMap<String, f64>) -> String {
    p.iter()
        .map(|(k, v)| format!("{k} = {v:.5}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Tracked and true box position (mm) and their difference (um).
fn plot_box(
    path: &Path,
    rec: &DecayRecord,
    ratio: f64,
    truth_t: &[f64],
    truth_x: &[f64],
    diffs: &[f64],
) -> Result<()> {
    use crate::plot::{save, LineChart};
    let tracked: Vec<(f64, f64)> = rec
        .t_s
        .iter()
        .zip(&rec.x_m)
        .map(|(&t, &x)| (t / ratio, x * 1e3))
        .collect();
    let truth: Vec<(f64, f64)> = truth_t
        .iter()
        .zip(truth_x)
        .map(|(&t, &x)| (t, x * 1e3))
        .collect();
    save(
        path,
        900,
        450,
        &LineChart {
            title: "Box position: tracked from the frames and the simulator's truth".into(),
            x_label: "true time t (s)".into(),
            y_label: "box x (mm)".into(),
            series: vec![
                ("simulator (truth)".into(), 0, truth),
                ("tracked".into(), 1, tracked),
            ],
            markers: false,
        },
    )?;
    let err: Vec<(f64, f64)> = rec
        .t_s
        .iter()
        .zip(diffs)
        .map(|(&t, &d)| (t / ratio, d * 1e6))
        .collect();
    let err_path = path.with_file_name("box_track_error.png");
    save(
        err_path,
        900,
        350,
        &LineChart {
            title: "Tracked minus true box position".into(),
            x_label: "true time t (s)".into(),
            y_label: "difference (um)".into(),
            series: vec![("tracked - truth".into(), 1, err)],
            markers: false,
        },
    )
}

/// `report.md`, its links relative to `dir`.
fn markdown(r: &DemoReport, dir: &Path) -> String {
    let rel = |p: &Path| -> String {
        p.strip_prefix(dir)
            .unwrap_or(p)
            .to_string_lossy()
            .replace('\\', "/")
    };
    let mut md = String::new();
    let _ = writeln!(md, "# gdamp demo\n");
    let _ = writeln!(
        md,
        "Everything here was made by `gdamp demo` in {:.1} s: a simulated free-decay damper with a \
         planted effect, rendered, tracked, fitted and diagnosed, and a simulated shaker scan. \
         Each measured figure stands beside the truth.\n",
        r.wall_s
    );
    let _ = writeln!(md, "## Summary\n\n```text");
    for l in &r.summary {
        let _ = writeln!(md, "{l}");
    }
    let _ = writeln!(md, "```\n");
    let s = &r.simulate;
    let _ = writeln!(
        md,
        "## 1. Simulate\n\nbannerman2011 with **{}** planted: {} (`gdamp simulate --preset bannerman2011 {}`). \
         Output: [`{}`]({}).\n",
        s.effect,
        fmt_params(&s.params_truth),
        s.flags,
        rel(&s.dir),
        rel(&s.dir.join("run.json"))
    );
    let f = &r.render;
    let _ = writeln!(
        md,
        "## 2. Render\n\n{} frames of {}x{} px at {} fps, {} m/px, in [`{}`]({}) (first frame below).\n\n![first frame]({})\n",
        f.frames,
        f.width_px,
        f.height_px,
        f.fps,
        f.scale_m_per_px,
        rel(&f.dir),
        rel(&f.dir.join("camera.toml")),
        rel(&first_frame(&f.dir))
    );
    let t = &r.track;
    let _ = writeln!(
        md,
        "## 3. Track\n\nBox found in {} of {} frames; tracked minus true box position: RMS {:.3e} m \
         ({:.4} px), largest {:.3e} m. Trajectory: [`{}`]({}).\n\n![tracked vs true box]({})\n\n\
         ![difference]({})\n",
        t.frames_with_box,
        t.frames,
        t.box_rms_m,
        t.box_rms_px,
        t.box_max_m,
        rel(&t.trajectory),
        rel(&t.trajectory),
        rel(&t.plot),
        rel(&t.plot.with_file_name("box_track_error.png"))
    );
    let fr = &r.friction;
    let _ = writeln!(
        md,
        "## 4. Fit friction and diagnose\n\nEq. 19: mu M_tot = {:.5} N from the tracked record, \
         {:.5} N from the simulator's trajectory; best model {} (truth: {}).\n\n![friction fit]({})\n",
        fr.mu_m_tot_n,
        fr.mu_m_tot_n_truth,
        fr.best_model,
        fr.best_model_truth,
        rel(&fr.plot)
    );
    let d = &r.diagnose;
    let _ = writeln!(
        md,
        "Diagnosis: cause **{}**, planted **{}** ({}).{}\n",
        d.cause,
        d.planted,
        if d.correct { "right" } else { "wrong" },
        if d.ambiguous_with.is_empty() {
            String::new()
        } else {
            format!(" Almost as good: {}.", d.ambiguous_with.join(", "))
        }
    );
    if !d.params.is_empty() {
        let _ = writeln!(
            md,
            "| parameter | fitted | stderr | truth |\n|---|---|---|---|"
        );
        for (k, c) in &d.params {
            let _ = writeln!(
                md,
                "| {k} | {:.6} | {:.6} | {} |",
                c.fitted,
                c.stderr,
                if c.truth.is_finite() {
                    format!("{:.6}", c.truth)
                } else {
                    "-".into()
                }
            );
        }
        let _ = writeln!(md);
    }
    if let (Some(b), Some(a), Some(g)) =
        (d.heldout_error_before, d.heldout_error_after, d.gain_ratio)
    {
        let _ = writeln!(
            md,
            "Held-out error {b:.2} before, {a:.2} after the extension (ratio {g:.3}).\n"
        );
    }
    let _ = writeln!(
        md,
        "Diagnose's own report: [`{}`]({}).\n",
        rel(&d.dir.join("report.md")),
        rel(&d.dir.join("report.md"))
    );
    for png in pngs(&d.dir) {
        let _ = writeln!(md, "![diagnose]({})\n", rel(&png));
    }
    let sc = &r.scan;
    let _ = writeln!(
        md,
        "## 5. Shaker scan\n\nsack2013, efficiency E / E_max from the force and acceleration records \
         (`gdamp power`) against the collision losses:\n\n| A (mm) | Gamma | efficiency | truth | power (W) | truth (W) |\n|---|---|---|---|---|---|"
    );
    for p in &sc.points {
        let o = |v: Option<f64>, d: usize| v.map_or("-".into(), |x| format!("{x:.d$}"));
        let _ = writeln!(
            md,
            "| {:.1} | {:.3} | {} | {:.4} | {} | {:.5} |",
            p.amplitude_m * 1e3,
            p.gamma,
            o(p.efficiency_measured, 4),
            p.efficiency_truth,
            o(p.power_measured_w, 5),
            p.power_truth_w
        );
    }
    let mm = |v: Option<f64>| v.map_or("-".into(), |a| format!("{:.1} mm", a * 1e3));
    let _ = writeln!(
        md,
        "\nThe measured efficiency peaks at A = {} (truth {}); seed 004 Eq. 13 predicts A_crit = {}.\n\n![efficiency]({})",
        mm(sc.peak_amplitude_m),
        mm(sc.peak_amplitude_truth_m),
        mm(sc.a_crit_predicted_m),
        rel(&sc.plot)
    );
    md
}

/// The first frame file of a render folder (for the report).
fn first_frame(dir: &Path) -> PathBuf {
    crate::track::frames_io::list_frames(dir)
        .ok()
        .and_then(|v| v.into_iter().next())
        .unwrap_or_else(|| dir.join("000000.png"))
}

/// The PNG files in `dir`, sorted.
fn pngs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "png"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}
