//! The physics of `scour`: particles as ECS components, weight functions, the
//! neighbour grid, and one module per physical model.
//!
//! Numerics are plain functions over cell-sorted slices (see [`particles::ParticleBuffers`]),
//! so each model can be unit-tested without a `World`; the engine crate wraps them in
//! thin systems. Equation numbers refer to Higuchi, Saitoh & Shimizu, *Fluid–solid
//! multiphase numerical simulation on local scour below a weir using coupling method of
//! E-MPS and DEM* (the "paper").
#![warn(missing_docs)]

pub mod boundaries;
pub mod clock;
pub mod components;
pub mod coupling;
pub mod dem;
pub mod emps;
pub mod geometry;
pub mod gravity;
pub mod health;
pub mod kernels;
pub mod neighbors;
pub mod parallel;
pub mod particles;
pub mod probes;
pub mod random;
pub mod real;
pub mod repose;
pub mod scour;
pub mod time_step;
pub mod uniform_flow;

/// The common surface: `use scour_systems::prelude::*;`.
pub mod prelude {
    pub use crate::clock::{Discretisation, StepClock};
    pub use crate::components::{
        BedBound, BufferSlot, ParticleBundle, ParticleId, Phase, Position, Pressure, Velocity,
    };
    pub use crate::gravity::Gravity;
    pub use crate::kernels::{GradientWeight, NumberDensityWeight, SmoothWeight, Weight};
    pub use crate::neighbors::{CellGrid, NeighborGrid};
    pub use crate::particles::{FluidRole, ParticleBuffers};
    pub use crate::real::{Real, Vector};
}
