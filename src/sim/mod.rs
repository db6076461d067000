//! The event-driven simulator of a granular damper (seed 000's model).
//!
//! Hard spheres in 3-D, no rotation, constant restitution (e_pp between beads,
//! e_pw with the walls). A box of mass M moves along x on a linear spring k;
//! its two end walls exchange momentum with the beads along x, its side walls
//! are fixed and reflect the transverse velocity. Between events every bead
//! flies freely (a parabola under the optional constant gravity) and the box
//! moves in closed form (harmonic; a Taylor series for the nonlinear spring),
//! so event times are exact roots:
//! quadratics for bead-bead and bead-side-wall contacts, and the earliest root
//! of a transcendental equation for the moving end walls, found by
//! conservative advancement with a guaranteed bound (see [`roots`]).
//!
//! Energy lost in one binary collision (seed 000):
//! dE = m1 m2 / (2 (m1 + m2)) (1 - e^2) (n . (v1 - v2))^2, split into
//! bead-bead, end-wall and side-wall classes as in its Fig. 7.
//!
//! **Inelastic collapse.** A dense layer pressed against a wall (the
//! "collected" phase) would suffer infinitely many collisions in finite time
//! with constant e < 1. Remedy (McNamara & Young's): a collision whose
//! normal approach speed is below `restitution.elastic_below_m_s` is elastic.
//! The layer then chatters at about that speed; its kinetic energy, m v^2 / 2
//! per bead, is ~1e-6 of the energies that matter, and the tests show the
//! decay does not depend on the threshold over a decade.
//! An elastic collision does not end a *resting* contact, though: a bead that
//! reaches a wall (or bead) at a numerically zero speed (below
//! `ZENO_BELOW_M_S` = 1 um/s, e.g. after a three-body collision) while the
//! wall accelerates into it would bounce at that speed, billions of times per
//! second (a Zeno sequence). Such a contact separates at `ZENO_SEPARATION_M_S`
//! = 1 mm/s instead; the energy this adds (m (1 mm/s)^2 / 2 per event) is
//! booked as a negative loss of its class, so the energy balance stays exact.
//!
//! **Parameters.** The `bannerman2011` preset follows the seed's table:
//! M / (N m) = 434 / (37 x 4.04) = 2.90 (DynamO's default set-up gives 2.93).
//!
//! ```no_run
//! let exp = gdamp::config::preset("bannerman2011").unwrap();
//! let run = gdamp::sim::simulate(&exp, &gdamp::sim::SimOptions::default()).unwrap();
//! println!("{} events, {:?} s to lose 95 %", run.summary.events, run.summary.t_loss_95_s);
//! ```

mod cells;
pub mod engine;
pub mod motion;
mod output;
pub mod packing;
pub mod roots;
pub mod scan;

pub use output::write_run;

use crate::config::Experiment;
use crate::error::Result;
use engine::{Engine, Params};
use motion::BoxMotion;
use serde::Serialize;

/// What to record besides the trajectory and energies.
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Record every bead's position at every sample (`particles.csv`).
    pub record_particles: bool,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Measure the largest overlap at every sample (O(N^2) per sample).
    pub check_overlap: bool,
}

/// One sample of `trajectory.csv`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TrajectoryRow {
    /// Time (s): 0 at the release (free decay) or at the drive's start.
    pub t_s: f64,
    /// Box centre along x (m): 0 at the spring's rest position (free decay)
    /// or at the drive's centre (shaker).
    pub box_x_m: f64,
    /// Box velocity (m/s).
    pub box_v_m_s: f64,
    /// The beads' centre of mass along x, in the same frame (m).
    pub granulate_x_m: f64,
    /// The beads' centre-of-mass velocity (m/s).
    pub granulate_v_m_s: f64,
}

/// One sample of `energy.csv` (J). `granulate_j` is the beads' kinetic
/// energy; `total_j` adds gravitational potential energy when there is gravity.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct EnergyRow {
    /// Time (s), as in [`TrajectoryRow::t_s`].
    pub t_s: f64,
    /// The box's kinetic energy.
    pub box_j: f64,
    /// The spring's potential energy (with its cubic term, if any).
    pub spring_j: f64,
    /// The beads' kinetic energy (translation and rotation).
    pub granulate_j: f64,
    /// Box + spring + granulate (+ gravitational potential energy).
    pub total_j: f64,
    /// Cumulative loss in bead-bead collisions.
    pub loss_pp_j: f64,
    /// Cumulative loss in collisions with the two end walls.
    pub loss_end_walls_j: f64,
    /// Cumulative loss in collisions with the side walls.
    pub loss_side_walls_j: f64,
    /// Energy taken by the spring's dashpot (`spring.damping_n_s_m`).
    pub loss_dashpot_j: f64,
    /// Work done by the moving spring anchor on box and spring
    /// (`spring.anchor_amplitude_m`), so that
    /// E(0) - total = losses + dashpot - anchor work; 0 with a fixed anchor.
    /// Written to `energy.csv` only when the anchor moves.
    pub work_anchor_j: f64,
}

/// One bead at one sample of `particles.csv`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ParticleRow {
    /// Time (s), as in [`TrajectoryRow::t_s`].
    pub t_s: f64,
    /// Bead number, 0-based, the same at every sample.
    pub id: usize,
    /// Centre along x (the spring's axis), in the frame of `box_x_m` (m).
    pub x_m: f64,
    /// Centre along y (m).
    pub y_m: f64,
    /// Centre along z, the camera's viewing axis (m).
    pub z_m: f64,
}

/// Sensor records of a driven (shaker) run.
#[derive(Debug, Clone, Default)]
pub struct ShakerRecord {
    /// Sample times (s) in the run's clock, from the first whole period
    /// after `drive.transient_s`.
    pub t_s: Vec<f64>,
    /// Force the shaker applies to the enclosure: M_enc a + c v (air
    /// damping, `drive.air_damping_n_s_m`) + the beads' wall impulses per
    /// sample interval (N), then the sensor chain (with `sensors.*.gain`).
    pub force_n: Vec<f64>,
    /// The enclosure's acceleration through the accelerometer chain
    /// (`sensors.accel`: lag, high-pass, gain, noise, ADC) (m/s^2).
    pub accel_m_s2: Vec<f64>,
    /// The exact dissipated power over the recorded whole periods.
    pub truth: Option<ShakerTruth>,
}

/// The run's headline numbers (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Collisions processed.
    pub events: u64,
    /// Collisions per second of wall-clock time.
    pub events_per_s: f64,
    /// Wall-clock time of the run (s).
    pub wall_s: f64,
    /// Bookkeeping steps of the end-wall search (not collisions).
    pub rechecks: u64,
    /// Bead-bead collisions.
    pub pair_collisions: u64,
    /// Bead collisions with the two end walls.
    pub end_wall_collisions: u64,
    /// Bead collisions with the side walls.
    pub side_wall_collisions: u64,
    /// E(end) / E(0).
    pub energy_fraction_final: f64,
    /// First time 50 % of the initial energy is lost (s); `None` if never.
    pub t_loss_50_s: Option<f64>,
    /// First time 90 % is lost (s).
    pub t_loss_90_s: Option<f64>,
    /// First time 95 % is lost (s): seed 000's figure of merit.
    pub t_loss_95_s: Option<f64>,
    /// Largest bead-bead or bead-wall overlap seen at the samples (m);
    /// measured only with `SimOptions::check_overlap`, else 0.
    pub max_overlap_m: f64,
}

/// Everything a run produced.
#[derive(Debug, Clone)]
pub struct SimRun {
    /// `trajectory.csv`: one row per sample.
    pub trajectory: Vec<TrajectoryRow>,
    /// `energy.csv`: one row per sample.
    pub energy: Vec<EnergyRow>,
    /// `particles.csv`: every bead at every sample (empty unless asked for).
    pub particles: Vec<ParticleRow>,
    /// Total momentum along x of box and beads at each sample (kg m/s).
    pub momentum_x: Vec<f64>,
    /// Spring and dashpot impulse plus gravity impulse, from 0 to each sample (N s).
    pub external_impulse_x: Vec<f64>,
    /// The sensor records of a driven run (`[drive]`); `None` for free decay.
    pub shaker: Option<ShakerRecord>,
    /// The headline numbers.
    pub summary: Summary,
}

/// Runs the simulator for the experiment.
pub fn simulate(exp: &Experiment, opts: &SimOptions) -> Result<SimRun> {
    exp.validate()?;
    let started = std::time::Instant::now();
    let b = &exp.container;
    let size = [b.length_m, b.width_m, b.height_m];
    let pk = &exp.particles;
    let rel = match &exp.initial.positions_csv {
        Some(path) => packing::read_positions(path, pk.n, pk.diameter_m, size)?,
        None => packing::arrange(
            exp.initial.arrangement,
            pk.n,
            pk.diameter_m,
            size,
            exp.run.seed,
        )?,
    };
    let (motion, x0) = match &exp.drive {
        Some(d) => (
            BoxMotion::Driven {
                amplitude_m: d.amplitude_m,
                omega_rad_s: 2.0 * std::f64::consts::PI * d.freq_hz,
            },
            0.0,
        ),
        None => (
            BoxMotion::spring_with(
                b.mass_kg,
                exp.spring_k_n_m(),
                exp.spring.damping_n_s_m,
                exp.gravity_m_s2[0],
                exp.initial.amplitude_m,
                &motion::SpringExtras::from_config(&exp.spring),
            ),
            exp.initial.amplitude_m,
        ),
    };
    let positions: Vec<[f64; 3]> = rel.iter().map(|p| [p[0] + x0, p[1], p[2]]).collect();
    let params = Params {
        bead_mass_kg: pk.mass_kg,
        diameter_m: pk.diameter_m,
        half_m: [0.5 * size[0], 0.5 * size[1], 0.5 * size[2]],
        e_pp: exp.restitution.e_pp,
        e_pw: exp.restitution.e_pw,
        elastic_below_m_s: exp.restitution.elastic_below_m_s,
        viscoelastic_v_ref_m_s: exp.restitution.viscoelastic_v_ref_m_s,
        beta: exp.restitution.tangential,
        gravity_m_s2: exp.gravity_m_s2,
    };
    let fs = exp.run.sample_hz;
    // Trajectory and energies: at the sample rate for a free decay; at most
    // 1 kHz for a driven run, whose sensor records take the full rate.
    let decimate = if exp.drive.is_some() {
        (fs / 1000.0).ceil().max(1.0)
    } else {
        1.0
    };
    let dt = decimate / fs;
    let n_samples = (exp.run.duration_s / dt + 1e-9).floor() as usize + 1;
    let window = exp
        .drive
        .as_ref()
        .map(|d| RecordWindow::new(d, exp.run.duration_s, fs));
    let (bins, bin_t0) = window
        .as_ref()
        .map(|w| (w.samples, w.t_start_s))
        .unwrap_or((0, 0.0));
    let mut engine = Engine::new(params, &positions, motion, bins, 1.0 / fs, bin_t0);

    let checkpoints: Vec<f64> = window
        .as_ref()
        .map(|w| vec![w.t_start_s, w.t_end_s])
        .unwrap_or_default();
    let mut checkpoint_losses = Vec::with_capacity(checkpoints.len());
    let mut next_cp = 0usize;

    let bar = opts
        .progress
        .then(|| crate::progress::bar(n_samples as u64, "simulating"));
    let mut out = Recorder::new(exp, opts, n_samples);
    // Runs the engine to every checkpoint up to `until`, recording the
    // cumulative losses and wall work there.
    let mut run_checkpoints = |engine: &mut Engine, until: f64| {
        while next_cp < checkpoints.len() && checkpoints[next_cp] <= until {
            while engine.step(checkpoints[next_cp]) {}
            checkpoint_losses.push((
                checkpoints[next_cp],
                engine.losses.total_j(),
                engine.wall_work_j,
            ));
            next_cp += 1;
        }
    };
    for k in 0..n_samples {
        let ts = k as f64 * dt;
        run_checkpoints(&mut engine, ts);
        while engine.step(ts) {}
        if let Some((_, msg)) = engine.motion.lost_stability() {
            return Err(crate::error::Error::param("spring.cubic_n_m3", msg));
        }
        out.sample(&engine, ts);
        if let Some(bar) = &bar {
            if k % 256 == 0 {
                bar.set_position(k as u64);
            }
        }
    }
    run_checkpoints(&mut engine, f64::INFINITY);
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let shaker = match (&exp.drive, &window) {
        (Some(d), Some(w)) => Some(shaker_record(&engine, d, w, fs, &checkpoint_losses, exp)?),
        _ => None,
    };
    let wall_s = started.elapsed().as_secs_f64();
    Ok(out.finish(&engine, wall_s, shaker))
}

/// The span a driven run's sensors record: whole drive periods after the
/// transient.
#[derive(Debug, Clone)]
struct RecordWindow {
    t_start_s: f64,
    t_end_s: f64,
    periods: usize,
    samples: usize,
}

impl RecordWindow {
    fn new(d: &crate::config::DriveConfig, duration_s: f64, fs: f64) -> Self {
        let period = 1.0 / d.freq_hz;
        let first = (d.transient_s / period - 1e-9).ceil();
        let t_start_s = first * period;
        let periods = ((duration_s - t_start_s) / period + 1e-9).floor().max(0.0) as usize;
        let t_end_s = t_start_s + periods as f64 * period;
        let samples = ((duration_s - t_start_s) * fs + 1e-9).floor() as usize + 1;
        RecordWindow {
            t_start_s,
            t_end_s,
            periods,
            samples,
        }
    }
}

/// Exact ground truth of a driven run over its whole recorded periods.
#[derive(Debug, Clone, Serialize)]
pub struct ShakerTruth {
    /// Collision losses per unit time over the window (W).
    pub power_w: f64,
    /// Work done by the walls on the beads per unit time (W); differs from
    /// `power_w` by the change of the beads' kinetic energy over the window.
    pub input_power_w: f64,
    /// Collision loss per drive period, E = 2 pi P / w (J).
    pub energy_per_cycle_j: f64,
    /// Start of the window of whole periods (s).
    pub t_start_s: f64,
    /// Its end (s).
    pub t_end_s: f64,
    /// Whole drive periods in the window.
    pub periods: usize,
    /// Drive frequency (Hz).
    pub drive_hz: f64,
    /// Drive displacement amplitude X (m).
    pub amplitude_m: f64,
    /// Gamma = X w^2 / g.
    pub gamma: f64,
    /// E / E_max with E_max = 4 m_p X^2 w^2, m_p the total bead mass.
    pub efficiency: f64,
    /// Total bead mass m_p (kg).
    pub particle_mass_kg: f64,
}

fn shaker_record(
    engine: &Engine,
    d: &crate::config::DriveConfig,
    w: &RecordWindow,
    fs: f64,
    cps: &[(f64, f64, f64)],
    exp: &Experiment,
) -> Result<ShakerRecord> {
    let dt = 1.0 / fs;
    let mut rec = ShakerRecord::default();
    rec.t_s.reserve(w.samples);
    for (k, j) in engine.wall_impulse_bins.iter().enumerate() {
        let t = w.t_start_s + k as f64 * dt;
        let state = engine.motion.at(t);
        let a = state.a_m_s2;
        rec.t_s.push(t);
        rec.accel_m_s2.push(a);
        rec.force_n
            .push(d.enclosure_mass_kg * a + d.air_damping_n_s_m * state.v_m_s + j / dt);
    }
    let seed = exp.run.seed;
    apply_channel(
        &mut rec.force_n,
        dt,
        &exp.sensors.force,
        seed.wrapping_mul(2).wrapping_add(1),
    )?;
    apply_channel(
        &mut rec.accel_m_s2,
        dt,
        &exp.sensors.accel,
        seed.wrapping_mul(2).wrapping_add(2),
    )?;
    let span = w.t_end_s - w.t_start_s;
    let (loss, work) = match cps {
        [(_, l0, w0), (_, l1, w1)] if span > 0.0 => ((l1 - l0) / span, (w1 - w0) / span),
        _ => (f64::NAN, f64::NAN),
    };
    let omega = 2.0 * std::f64::consts::PI * d.freq_hz;
    let m_p = exp.particles.mass_kg * exp.particles.n as f64;
    let e_cycle = loss / d.freq_hz;
    let e_max = 4.0 * m_p * d.amplitude_m.powi(2) * omega * omega;
    rec.truth = Some(ShakerTruth {
        power_w: loss,
        input_power_w: work,
        energy_per_cycle_j: e_cycle,
        t_start_s: w.t_start_s,
        t_end_s: w.t_end_s,
        periods: w.periods,
        drive_hz: d.freq_hz,
        amplitude_m: d.amplitude_m,
        gamma: d.amplitude_m * omega * omega / 9.80665,
        efficiency: if e_max > 0.0 {
            e_cycle / e_max
        } else {
            f64::NAN
        },
        particle_mass_kg: m_p,
    });
    Ok(rec)
}

/// Applies one channel's sensor model to a record.
fn apply_channel(
    values: &mut [f64],
    dt_s: f64,
    c: &crate::config::ChannelConfig,
    seed: u64,
) -> Result<()> {
    use crate::render::sensors::{apply_sensor, SensorOptions, StrayTone};
    let opts = SensorOptions {
        noise_std: c.noise_std,
        quantisation_bits: c.quantisation_bits,
        full_scale: c.full_scale,
        lag_s: c.lag_s,
        highpass_hz: c.highpass_hz,
        stray_tone: c.tone_hz.map(|f| StrayTone {
            freq_hz: f,
            amplitude: c.tone_amplitude,
            phase_rad: 0.0,
        }),
    };
    if c.gain != 1.0 {
        for v in values.iter_mut() {
            *v *= c.gain;
        }
    }
    apply_sensor(values, dt_s, &opts, seed)
}

/// Collects the samples of a run.
struct Recorder {
    record_particles: bool,
    box_mass_kg: f64,
    trajectory: Vec<TrajectoryRow>,
    energy: Vec<EnergyRow>,
    particles: Vec<ParticleRow>,
    momentum_x: Vec<f64>,
    external_impulse_x: Vec<f64>,
    check_overlap: bool,
    max_overlap_m: f64,
    /// Scratch: the beads at the current sample.
    states: Vec<engine::BeadState>,
}

impl Recorder {
    fn new(exp: &Experiment, opts: &SimOptions, n: usize) -> Self {
        let driven = exp.drive.as_ref();
        Recorder {
            record_particles: opts.record_particles,
            box_mass_kg: driven
                .map(|d| d.enclosure_mass_kg)
                .unwrap_or(exp.container.mass_kg),
            trajectory: Vec::with_capacity(n),
            energy: Vec::with_capacity(n),
            particles: Vec::new(),
            momentum_x: Vec::with_capacity(n),
            external_impulse_x: Vec::with_capacity(n),
            check_overlap: opts.check_overlap,
            max_overlap_m: 0.0,
            states: Vec::new(),
        }
    }

    fn sample(&mut self, e: &Engine, t: f64) {
        let p = e.params();
        let m = p.bead_mass_kg;
        let g = p.gravity_m_s2;
        let inertia = engine::INERTIA_Q * m * (0.5 * p.diameter_m).powi(2);
        let bs = e.motion.at(t);
        let n = e.n();
        let (mut sx, mut sv, mut ke, mut pe_g, mut px) = (0.0, 0.0, 0.0, 0.0, 0.0);
        self.states.clear();
        self.states.extend(e.beads_at(t));
        for (id, s) in self.states.iter().enumerate() {
            sx += s.r_m[0];
            sv += s.v_m_s[0];
            px += m * s.v_m_s[0];
            ke += 0.5 * m * (s.v_m_s[0].powi(2) + s.v_m_s[1].powi(2) + s.v_m_s[2].powi(2))
                + 0.5
                    * inertia
                    * (s.w_rad_s[0].powi(2) + s.w_rad_s[1].powi(2) + s.w_rad_s[2].powi(2));
            pe_g -= m * (g[0] * s.r_m[0] + g[1] * s.r_m[1] + g[2] * s.r_m[2]);
            if self.record_particles {
                self.particles.push(ParticleRow {
                    t_s: t,
                    id,
                    x_m: s.r_m[0],
                    y_m: s.r_m[1],
                    z_m: s.r_m[2],
                });
            }
        }
        if self.check_overlap {
            self.max_overlap_m = self.max_overlap_m.max(overlap(&self.states, bs.x_m, p));
        }
        let nf = n.max(1) as f64;
        self.trajectory.push(TrajectoryRow {
            t_s: t,
            box_x_m: bs.x_m,
            box_v_m_s: bs.v_m_s,
            granulate_x_m: if n > 0 { sx / nf } else { bs.x_m },
            granulate_v_m_s: if n > 0 { sv / nf } else { bs.v_m_s },
        });
        let big_m = self.box_mass_kg;
        let box_j = 0.5 * big_m * bs.v_m_s * bs.v_m_s;
        let spring_j = e.motion.spring_energy_j(t, bs.x_m);
        pe_g -= big_m * g[0] * bs.x_m;
        let l = e.losses;
        self.energy.push(EnergyRow {
            t_s: t,
            box_j,
            spring_j,
            granulate_j: ke,
            total_j: box_j + spring_j + ke + pe_g,
            loss_pp_j: l.pp_j,
            loss_end_walls_j: l.end_walls_j,
            loss_side_walls_j: l.side_walls_j,
            loss_dashpot_j: e.motion.dashpot_loss(t),
            work_anchor_j: e.motion.anchor_work(t),
        });
        self.momentum_x.push(px + big_m * bs.v_m_s);
        let m_tot = big_m + m * n as f64;
        self.external_impulse_x
            .push(e.motion.external_impulse(t) + m_tot * g[0] * t);
    }

    fn finish(self, e: &Engine, wall_s: f64, shaker: Option<ShakerRecord>) -> SimRun {
        let e0 = self.energy.first().map(|r| r.total_j).unwrap_or(0.0);
        let t_loss = |frac: f64| -> Option<f64> {
            if shaker.is_some() || e0 <= 0.0 {
                return None;
            }
            let target = e0 * (1.0 - frac);
            let rows = &self.energy;
            for w in rows.windows(2) {
                if w[1].total_j <= target {
                    let (a, b) = (w[0], w[1]);
                    let s = if a.total_j > b.total_j {
                        ((a.total_j - target) / (a.total_j - b.total_j)).clamp(0.0, 1.0)
                    } else {
                        1.0
                    };
                    return Some(a.t_s + s * (b.t_s - a.t_s));
                }
            }
            None
        };
        let final_e = self.energy.last().map(|r| r.total_j).unwrap_or(0.0);
        let c = e.counts;
        let summary = Summary {
            events: c.collisions(),
            events_per_s: c.collisions() as f64 / wall_s.max(1e-12),
            wall_s,
            rechecks: c.recheck,
            pair_collisions: c.pair,
            end_wall_collisions: c.end_wall,
            side_wall_collisions: c.side_wall,
            energy_fraction_final: if e0 > 0.0 { final_e / e0 } else { f64::NAN },
            t_loss_50_s: t_loss(0.5),
            t_loss_90_s: t_loss(0.9),
            t_loss_95_s: t_loss(0.95),
            max_overlap_m: self.max_overlap_m,
        };
        SimRun {
            trajectory: self.trajectory,
            energy: self.energy,
            particles: self.particles,
            momentum_x: self.momentum_x,
            external_impulse_x: self.external_impulse_x,
            shaker,
            summary,
        }
    }
}

/// Largest overlap between beads, or of a bead through a wall (m; 0 if none).
fn overlap(states: &[engine::BeadState], box_x_m: f64, p: &Params) -> f64 {
    let r = 0.5 * p.diameter_m;
    let mut worst: f64 = 0.0;
    for (i, s) in states.iter().enumerate() {
        let rel = [s.r_m[0] - box_x_m, s.r_m[1], s.r_m[2]];
        for (x, h) in rel.iter().zip(p.half_m) {
            worst = worst.max(x.abs() - (h - r));
        }
        for q in &states[i + 1..] {
            let d2 = (0..3).map(|a| (s.r_m[a] - q.r_m[a]).powi(2)).sum::<f64>();
            worst = worst.max(p.diameter_m - d2.sqrt());
        }
    }
    worst.max(0.0)
}
