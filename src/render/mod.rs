//! What the instruments see of a simulation run: camera frames
//! ([`frames`]) and force/acceleration sensor signals ([`sensors`]).

pub mod frames;
pub mod sensors;
