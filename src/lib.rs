//! # gdamp: granular-damper experiments
//!
//! The modules follow the data:
//!
//! * [`config`]: experiment files (TOML) and built-in presets;
//! * [`sim`]: the event-driven hard-sphere simulator of a box of beads on a
//!   spring (or on a shaker), the oracle every analysis is checked against;
//! * [`render`]: synthetic camera frames and sensor signals from a simulation;
//! * [`track`]: the gradient Hough circle detector, box finder and linker;
//! * [`power`]: dissipated power from force and acceleration records (FFT);
//! * [`friction`]: effective friction from the decay of the oscillation;
//! * [`diagnose`]: what the simulation gets wrong, and why (free decay and shaker);
//! * [`predict`]: the seeds' closed-form design formulas;
//! * [`io`]: CSV tables and atomic output files; [`plot`]: PNG/SVG figures;
//! * [`demo`]: the whole pipeline on made-up data (`gdamp demo`);
//! * [`shard`]: `--shard I/N` splits of batch commands and `gdamp merge`.
//!
//! Units are SI and in every name (`dt_s`, `radius_px`, `force_n`).

#![warn(missing_docs)]

pub mod config;
pub mod demo;
pub mod diagnose;
pub mod error;
pub mod friction;
pub mod io;
pub mod plot;
pub mod power;
pub mod predict;
pub mod progress;
pub mod render;
pub mod shard;
pub mod sim;
pub mod track;

pub use error::{Error, Result};

/// The crate version, written into every `run.json`.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
