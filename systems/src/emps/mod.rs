//! Explicit Moving Particle Simulation (E-MPS) of the water, eqs. 5–12 of the paper,
//! time-stepped as Oochi et al. (2010).
//!
//! | module | model | equations |
//! |---|---|---|
//! | [`reference`] | reference densities `n0`, `ng0`, `λ0` of a square lattice | 6, 11, 12 |
//! | [`number_density`] | particle number density with the solid scaling | 5, 6, 8 |
//! | [`oochi2010_pressure`] | weakly compressible pressure and its gradient | 9, 10, 11 |
//! | [`laplacian_viscosity`] | Laplacian model of the viscous term | 12 |
//! | [`oochi2010_time_step`] | predictor–corrector of the E-MPS step | 2 |

pub mod laplacian_viscosity;
pub mod number_density;
pub mod oochi2010_pressure;
pub mod oochi2010_time_step;
pub mod reference;

use bevy_ecs::prelude::*;

use crate::kernels::{GradientWeight, NumberDensityWeight};
use crate::real::Real;
pub use reference::ReferenceDensities;

/// Number of space dimensions, `d` in eqs. 11–12 (vertical 2D).
pub const DIMENSIONS: Real = 2.0;

/// Everything the E-MPS models need, resolved from the scene at start-up.
#[derive(Resource, Clone, Debug)]
pub struct EmpsParameters {
    /// Rest density of water `ρ0` (kg/m³).
    pub rest_density: Real,
    /// Kinematic viscosity `ν` (m²/s).
    pub kinematic_viscosity: Real,
    /// Numerical sound speed `c` (m/s).
    pub sound_speed: Real,
    /// Weight of the number density (eq. 5) at its effective radius.
    pub density_weight: NumberDensityWeight,
    /// Weight of the pressure gradient (eq. 10).
    pub gradient_weight: GradientWeight,
    /// Weight of the Laplacian (eq. 5 at the Laplacian radius).
    pub laplacian_weight: NumberDensityWeight,
    /// Reference values of the lattice at the radii above.
    pub reference: ReferenceDensities,
}
