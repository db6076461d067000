//! Tracking beads and box in camera frames, following the pipeline:
//!
//! * [`hough`]: the fast gradient Hough circle detector with sub-pixel
//!   refinement ([`hough::detect_circles`]);
//! * [`score`]: scoring detections against ground truth (Hungarian matching).
//!
//! Image convention throughout: pixel (col c, row r) is centred at (c, r) px,
//! x to the right, y down.

pub mod hough;
pub mod link;
pub mod score;
pub mod walls;

pub use hough::{detect_circles, Detection, HoughOptions};
