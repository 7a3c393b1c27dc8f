//! Effects of the water model: `gravity`, `viscosity` (eq. 12), `emps_pressure` (eqs. 8–11).

use bevy_ecs::prelude::*;

use super::{requires_fluid, requires_moving_particles};
use crate::metrics::Metrics;
use crate::plugin::{Plugin, SceneContext, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use scour_systems::clock::Discretisation;
use scour_systems::emps::{self, EmpsParameters};
use scour_systems::gravity::{Gravity, apply_gravity};
use scour_systems::neighbors::NeighborGrid;
use scour_systems::particles::ParticleBuffers;

/// `gravity`: `g` on the fluid (eq. 2).
pub struct GravityEffect;

impl Plugin for GravityEffect {
    fn effect(&self) -> &'static str {
        "gravity"
    }
    fn summary(&self) -> &'static str {
        "gravitational acceleration on the water and (through the DEM) the sand"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_moving_particles(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let g = vector(builder.scene.gravity_m_s2);
        // The grains take g inside the DEM step; the fluid here.
        builder.world.insert_resource(Gravity(g));
        if !builder.scene.fluids.is_empty() || builder.scene.inflow.is_some() {
            builder.add_systems(Stage::BodyForces, apply_gravity);
        }
    }
}

/// `viscosity`: the Laplacian model of eq. 12.
pub struct ViscosityEffect;

impl Plugin for ViscosityEffect {
    fn effect(&self) -> &'static str {
        "viscosity"
    }
    fn summary(&self) -> &'static str {
        "viscous term by the Laplacian model (eq. 12)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.add_systems(Stage::ViscousForces, emps::apply_viscosity);
    }
}

/// `emps_pressure`: number density, pressure and the pressure-gradient corrector
/// (eqs. 8–11).
pub struct EmpsPressureEffect;

impl Plugin for EmpsPressureEffect {
    fn effect(&self) -> &'static str {
        "emps_pressure"
    }
    fn summary(&self) -> &'static str {
        "E-MPS number density, pressure and gradient corrector (eqs. 8-11)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.add_metric("elastic_energy_j");
        builder
            .add_systems(Stage::Pressure, emps::solve_pressure)
            .add_systems(Stage::Measure, measure_elastic_energy);
    }
}

/// System: the elastic energy of the water (J/m, [`emps::elastic_energy`]).
pub fn measure_elastic_energy(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    parameters: Res<EmpsParameters>,
    discretisation: Res<Discretisation>,
    mut metrics: ResMut<Metrics>,
) {
    let l0 = discretisation.particle_spacing;
    let energy = emps::elastic_energy(&mut particles, &mut neighbors, &parameters, l0 * l0);
    metrics.set("elastic_energy_j", energy);
}
