//! The engine core: buffers, neighbour grid, fluid predictor, finiteness check, standard metrics and probes.

use bevy_ecs::prelude::*;

use crate::measure::{ProbeSet, measure_probes, measure_state};
use crate::plugin::{Plugin, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use crate::setup::STANDARD_COLUMNS;
use scour_systems::boundaries::ParticleIds;
use scour_systems::boundaries::domain::{DomainExits, remove_escaped_particles};
use scour_systems::clock::{Discretisation, StepClock};
use scour_systems::components::ParticleId;
use scour_systems::emps::{self, EmpsParameters, ReferenceDensities};
use scour_systems::health::{Instability, check_finite_state};
use scour_systems::kernels::{GradientWeight, NumberDensityWeight};
use scour_systems::neighbors::{CellGrid, NeighborGrid, update_neighbor_grid};
use scour_systems::particles::{
    ComponentSync, ParticleBuffers, gather_particles, scatter_particles,
};
use scour_systems::real::Vector;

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
        // The grid answers every query of every model: the fluid radii, grain contacts
        // (with the bed-release touch tolerance) and the coupling's velocity average.
        let grain_reach = scene.materials.sand.as_ref().map_or(0.0, |s| {
            s.diameter_m * scour_systems::coupling::bed_release::TOUCH_TOLERANCE
        });
        let max_radius = density_weight
            .re
            .max(gradient_weight.re)
            .max(laplacian_weight.re)
            .max(grain_reach)
            .max(scene.coupling.fluid_velocity_radius_factor * l0);
        let grow = Vector::splat((n.wall_layers + n.dummy_layers + 1) as f64 * l0);
        let grid = CellGrid::new(
            vector(scene.domain.min_m) - grow,
            vector(scene.domain.max_m) + grow,
            max_radius,
            n.neighbor_skin_factor * l0,
        )
        // Density and gradient passes are two of the step's three pair passes.
        .with_inner_radius(density_weight.re.max(gradient_weight.re))
        // Grain contacts and the bed release's touch test.
        .with_contact_radius(grain_reach);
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
        // Every step until the simulation has seen what its systems access.
        builder.world.insert_resource(ComponentSync::default());
        builder
            .world
            .insert_resource(NeighborGrid::new(grid).with_lists(n.neighbor_lists));
        builder.world.insert_resource(StepClock {
            dt_s: n.time_step_s,
            ..Default::default()
        });
        builder.world.insert_resource(Instability::default());
        builder.world.insert_resource(DomainExits {
            min: vector(scene.domain.min_m),
            max: vector(scene.domain.max_m),
            fluid_total: 0,
            grains_total: 0,
            periodic_x: false,
        });
        builder
            .world
            .insert_resource(ProbeSet(scene.probes.clone()));
        let spawned = builder
            .world
            .query::<&ParticleId>()
            .iter(builder.world)
            .count() as u32;
        builder.world.insert_resource(ParticleIds { next: spawned });
        // The run state of the core; the buffers keep their cell-sorted order, which
        // fixes the order of every sum.
        builder
            .checkpoint::<ParticleBuffers>()
            .checkpoint::<NeighborGrid>()
            .checkpoint::<StepClock>()
            .checkpoint::<DomainExits>()
            .checkpoint::<ParticleIds>()
            .checkpoint::<crate::metrics::Metrics>()
            .checkpoint::<crate::outputs::TextOutputs>();
        for column in STANDARD_COLUMNS {
            builder.add_metric(column);
        }
        builder.add_metric("n_escaped_total");
        for probe in &scene.probes {
            builder.add_metric(probe.name());
        }
        builder
            .add_prepare_systems(Stage::Gather, gather_particles)
            .add_prepare_systems(Stage::NeighborBuild, update_neighbor_grid)
            .add_systems(Stage::Gather, gather_particles)
            .add_systems(Stage::NeighborBuild, update_neighbor_grid)
            .add_systems(
                Stage::Check,
                (check_finite_state, remove_escaped_particles).chain(),
            )
            .add_systems(Stage::Scatter, scatter_particles)
            .add_systems(Stage::Measure, (measure_state, measure_escapes).chain());
        // A dry scene (DEM only) schedules no fluid system.
        let has_fluid = !scene.fluids.is_empty() || scene.inflow.is_some();
        if has_fluid {
            builder.add_systems(Stage::Predict, emps::predict_fluid);
        }
        if !scene.probes.is_empty() {
            builder.add_systems(Stage::Measure, measure_probes);
        }
    }
}

/// System: particles that left the domain so far.
pub fn measure_escapes(exits: Res<DomainExits>, mut metrics: ResMut<crate::metrics::Metrics>) {
    metrics.set(
        "n_escaped_total",
        (exits.fluid_total + exits.grains_total) as f64,
    );
}
