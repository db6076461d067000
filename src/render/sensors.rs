//! Sensor signals: noise, quantisation, lag, high-pass (under construction).
