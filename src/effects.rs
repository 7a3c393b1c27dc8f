//! The engine core and the built-in effects, registered through the public plug-in
//! API like any researcher's plug-in.
//!
//! | effect | systems | stage |
//! |---|---|---|
//! | (core) | `gather_particles`, `update_neighbor_grid`, `predict_fluid`, `check_finite_state`, `scatter_particles`, `measure_state`, `measure_probes` | every stage it names |
//! | `gravity` | `apply_gravity` | body forces |
//! | `viscosity` | `apply_viscosity` (eq. 12) | viscous forces |
//! | `emps_pressure` | `solve_pressure` (eqs. 8–11) | pressure |

use bevy_ecs::prelude::*;

use crate::measure::{ProbeSet, measure_probes, measure_state};
use crate::plugin::{Plugin, Registry, SceneContext, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use crate::setup::STANDARD_COLUMNS;
use scour_systems::clock::{Discretisation, StepClock};
use scour_systems::components::Phase;
use scour_systems::emps::{self, EmpsParameters, ReferenceDensities};
use scour_systems::gravity::{Gravity, apply_gravity};
use scour_systems::health::{Instability, check_finite_state};
use scour_systems::kernels::{GradientWeight, NumberDensityWeight};
use scour_systems::neighbors::{CellGrid, NeighborGrid, update_neighbor_grid};
use scour_systems::particles::{ParticleBuffers, gather_particles, scatter_particles};
use scour_systems::real::Vector;

/// Registers the core and every built-in effect.
pub fn register_builtin(registry: &mut Registry) {
    registry
        .register_core(Core)
        .register(GravityEffect)
        .register(ViscosityEffect)
        .register(EmpsPressureEffect);
}

fn requires_fluid(scene: &SceneContext, effect: &str) -> Result<(), String> {
    if scene.count(Phase::Fluid) == 0 {
        Err(format!(
            "effect `{effect}` needs fluid particles, and the scene has none (add a fluid region)"
        ))
    } else {
        Ok(())
    }
}

/// The engine core: buffers, neighbour grid, the fluid predictor, the finiteness
/// check, and the standard metrics and probes.
pub struct Core;

impl Plugin for Core {
    fn effect(&self) -> &'static str {
        "core"
    }

    fn summary(&self) -> &'static str {
        "gather/scatter, neighbour grid, E-MPS predictor, metrics and probes"
    }

    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        let n = &scene.numerics;
        let l0 = n.particle_spacing_m;
        let water = &scene.materials.water;
        let density_weight = NumberDensityWeight {
            re: n.number_density_radius_factor * l0,
        };
        let gradient_weight = GradientWeight {
            re: n.gradient_radius_factor * l0,
        };
        let laplacian_weight = NumberDensityWeight {
            re: n.laplacian_radius_factor * l0,
        };
        let reference = ReferenceDensities::square_lattice(
            l0,
            density_weight,
            gradient_weight,
            laplacian_weight,
        );
        let max_radius = density_weight
            .re
            .max(gradient_weight.re)
            .max(laplacian_weight.re);
        let grow = Vector::splat((n.wall_layers + n.dummy_layers + 1) as f64 * l0);
        let grid = CellGrid::new(
            vector(scene.domain.min_m) - grow,
            vector(scene.domain.max_m) + grow,
            max_radius,
            n.neighbor_skin_factor * l0,
        );
        builder.world.insert_resource(EmpsParameters {
            rest_density: water.density_kg_m3,
            kinematic_viscosity: water.kinematic_viscosity_m2_s,
            sound_speed: n.sound_speed_m_s,
            density_weight,
            gradient_weight,
            laplacian_weight,
            reference,
        });
        builder.world.insert_resource(Discretisation {
            particle_spacing: l0,
            fluid_particle_mass: water.density_kg_m3 * l0 * l0,
        });
        builder.world.insert_resource(ParticleBuffers {
            bed_density_scale: 1.0,
            ..Default::default()
        });
        builder.world.insert_resource(NeighborGrid::new(grid));
        builder.world.insert_resource(StepClock {
            dt_s: n.time_step_s,
            ..Default::default()
        });
        builder.world.insert_resource(Instability::default());
        builder
            .world
            .insert_resource(ProbeSet(scene.probes.clone()));
        for column in STANDARD_COLUMNS {
            builder.add_metric(column);
        }
        for probe in &scene.probes {
            builder.add_metric(probe.name());
        }
        builder
            .add_prepare_systems(Stage::Gather, gather_particles)
            .add_prepare_systems(Stage::NeighborBuild, update_neighbor_grid)
            .add_systems(Stage::Gather, gather_particles)
            .add_systems(Stage::NeighborBuild, update_neighbor_grid)
            .add_systems(Stage::Predict, emps::predict_fluid)
            .add_systems(Stage::Check, check_finite_state)
            .add_systems(Stage::Scatter, scatter_particles)
            .add_systems(Stage::Measure, (measure_state, measure_probes).chain());
    }
}

/// `gravity`: `g` on the fluid (eq. 2).
pub struct GravityEffect;

impl Plugin for GravityEffect {
    fn effect(&self) -> &'static str {
        "gravity"
    }
    fn summary(&self) -> &'static str {
        "gravitational acceleration on the moving particles"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let g = vector(builder.scene.gravity_m_s2);
        builder.world.insert_resource(Gravity(g));
        builder.add_systems(Stage::BodyForces, apply_gravity);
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
        builder.add_systems(Stage::Pressure, emps::solve_pressure);
    }
}
