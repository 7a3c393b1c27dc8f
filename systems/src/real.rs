//! Scalar and vector types of the whole engine.
//!
//! One alias for the floating-point type, so that a later switch (for instance to
//! `f32` in the hot loops, once a test shows the accuracy holds) is a one-line change.

/// Floating-point type of every physical quantity.
pub type Real = f64;

/// A vector in the vertical plane: `x` downstream, `y` up (m, m/s, m/s², …).
pub type Vector = glam::DVec2;

/// A 2×2 matrix in the vertical plane (the corrective matrix of the gradient, 1).
pub type Matrix = glam::DMat2;
