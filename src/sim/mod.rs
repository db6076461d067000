//! The event-driven simulator (under construction).
