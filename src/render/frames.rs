//! Camera frames of a simulation run (under construction).
