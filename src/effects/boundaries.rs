//! Effects `inflow` and `outflow`: the inlet and the free outfall.

use bevy_ecs::prelude::*;

use crate::metrics::Metrics;
use crate::plugin::{Plugin, SceneContext, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use scour_systems::boundaries::inflow::{Inflow, feed_inflow};
use scour_systems::boundaries::outflow::{Outflow, drain_outflow};

/// `inflow`: water enters at the scene's unit discharge and depth.
pub struct InflowEffect;

impl Plugin for InflowEffect {
    fn effect(&self) -> &'static str {
        "inflow"
    }
    fn summary(&self) -> &'static str {
        "inlet emitting water columns at a unit-width discharge"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        // Its values are checked with the scene, by field (`crate::channel_ends`).
        if scene.scene.inflow.is_none() {
            return Err(
                "effect `inflow` needs an `inflow: Some(InflowBoundary(...))` section".into(),
            );
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        let b = scene.inflow.as_ref().expect("checked");
        let l0 = scene.numerics.particle_spacing_m;
        builder.world.insert_resource(Inflow::new(
            b.x_m,
            b.bottom_m,
            b.depth(vector(scene.gravity_m_s2).length()),
            b.unit_discharge_m2_s,
            l0,
            b.buffer_length_factor * l0,
        ));
        builder.checkpoint::<Inflow>().add_metric("n_inflow_total");
        builder
            .add_systems(Stage::Integrate, feed_inflow)
            .add_systems(Stage::Measure, measure_inflow);
    }
}

/// `outflow`: a free outfall that removes and counts what leaves the domain.
pub struct OutflowEffect;

impl Plugin for OutflowEffect {
    fn effect(&self) -> &'static str {
        "outflow"
    }
    fn summary(&self) -> &'static str {
        "free outfall removing (and counting) particles that leave the domain"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.scene.outflow.is_none() {
            return Err(
                "effect `outflow` needs an `outflow: Some(OutflowBoundary(...))` section".into(),
            );
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        builder.world.insert_resource(Outflow {
            x: scene.outflow.as_ref().expect("checked").x_m,
            domain_min: vector(scene.domain.min_m),
            domain_max: vector(scene.domain.max_m),
            fluid_removed_total: 0,
            grains_removed_total: 0,
        });
        builder
            .checkpoint::<Outflow>()
            .add_metric("n_outflow_total")
            .add_metric("n_grains_out_total");
        builder
            .add_systems(Stage::Integrate, drain_outflow.after(feed_inflow))
            .add_systems(Stage::Measure, measure_outflow);
    }
}

/// System: water emitted so far.
pub fn measure_inflow(inflow: Res<Inflow>, mut metrics: ResMut<Metrics>) {
    metrics.set("n_inflow_total", inflow.emitted_total as f64);
}

/// System: water and grains removed so far.
pub fn measure_outflow(outflow: Res<Outflow>, mut metrics: ResMut<Metrics>) {
    metrics.set("n_outflow_total", outflow.fluid_removed_total as f64);
    metrics.set("n_grains_out_total", outflow.grains_removed_total as f64);
}

/// `periodic_x`: the domain's two ends join (see [`crate::periodic`] for what the
/// scene must satisfy, checked when it is validated).
pub struct PeriodicXEffect;

impl Plugin for PeriodicXEffect {
    fn effect(&self) -> &'static str {
        crate::periodic::EFFECT
    }
    fn summary(&self) -> &'static str {
        "the domain repeats along x: neighbours, contacts and walls across the seam"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let (min, length) = crate::periodic::period_of(builder.scene).expect("listed");
        let mut neighbors = builder
            .world
            .resource_mut::<scour_systems::neighbors::NeighborGrid>();
        neighbors.grid = neighbors.grid.clone().with_periodic_x(min, length);
        neighbors.force_rebuild = true;
        builder
            .world
            .resource_mut::<scour_systems::boundaries::domain::DomainExits>()
            .periodic_x = true;
    }
}

/// The tailwater probe of effect `tailgate`: a strip across the channel.
#[derive(Resource, Clone, Debug)]
pub struct TailwaterProbe {
    /// Centre of the strip (m).
    pub x: f64,
    /// Half its width (m).
    pub half_width: f64,
    /// A water particle's area, `l0²` (m²).
    pub particle_area: f64,
}

/// `tailgate`: the tail gate (laid with the walls, [`crate::channel_ends`]) and the
/// metrics column `tailwater_depth_m`, the water depth at its probe.
pub struct TailgateEffect;

impl Plugin for TailgateEffect {
    fn effect(&self) -> &'static str {
        crate::channel_ends::EFFECT
    }
    fn summary(&self) -> &'static str {
        "sharp-crested tail gate setting the downstream water level; tailwater depth"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["outflow"]
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        let gate = scene.tailgate.as_ref().expect("validated with the scene");
        let l0 = scene.numerics.particle_spacing_m;
        builder.world.insert_resource(TailwaterProbe {
            x: crate::channel_ends::probe_x(scene, gate),
            half_width: crate::channel_ends::PROBE_HALF_WIDTH * l0,
            particle_area: l0 * l0,
        });
        builder.add_metric("tailwater_depth_m");
        builder.add_systems(Stage::Measure, measure_tailwater);
    }
}

/// System: the water depth at the tailwater probe.
pub fn measure_tailwater(
    probe: Res<TailwaterProbe>,
    particles: Res<scour_systems::particles::ParticleBuffers>,
    mut metrics: ResMut<Metrics>,
) {
    let depth = scour_systems::boundaries::tailwater::water_depth_in_strip(
        &particles.position,
        &particles.phase,
        probe.x,
        probe.half_width,
        probe.particle_area,
    );
    metrics.set("tailwater_depth_m", depth);
}
