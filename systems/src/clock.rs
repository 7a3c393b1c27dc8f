//! Simulated time of the run.

use bevy_ecs::prelude::*;

use crate::real::Real;

/// The step being computed: systems read `dt` from here, never from the scene.
#[derive(
    Resource, Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize,
)]
pub struct StepClock {
    /// Steps completed before this one.
    pub step: u64,
    /// Simulated time at the start of the step (s).
    pub time_s: Real,
    /// Length of this step (s).
    pub dt_s: Real,
}

/// Simulation-wide constants of the discretisation.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct Discretisation {
    /// Particle spacing `l0` (m).
    pub particle_spacing: Real,
    /// Mass of a fluid particle per metre of width, `ρ0 l0²` (kg/m).
    pub fluid_particle_mass: Real,
}
