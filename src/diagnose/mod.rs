//! What the simulation gets wrong: compare a measurement with an ensemble of
//! simulations, fit a catalogue of physical extensions, name the cause.
//!
//! * free decay (this module): a trajectory (`t_s`, `box_x_m`) against the
//!   simulator's ensemble over bead arrangements;
//! * [`shaker`]: force and acceleration records of a shaker test.

pub mod shaker;
