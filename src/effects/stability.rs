//! Effect `stability_monitor`: stops an unstable run with a diagnosis.

use bevy_ecs::prelude::*;

use crate::metrics::Metrics;
use crate::plugin::{Plugin, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use scour_systems::boundaries::domain::remove_escaped_particles;
use scour_systems::health::{
    PlacementMargins, StabilityLimits, WallLines, check_finite_state, check_particle_placement,
    check_speed_bounds,
};

/// `stability_monitor`: stops the run with a diagnosis when a particle breaks the
/// particle Courant bound, runs away, lies inside a wall or clusters with another
/// (beside the core's finiteness check); records the margins as metrics.
pub struct StabilityMonitorEffect;

impl Plugin for StabilityMonitorEffect {
    fn effect(&self) -> &'static str {
        "stability_monitor"
    }
    fn summary(&self) -> &'static str {
        "stops an unstable run with a diagnosis (Courant bound, runaway speed, wall penetration, clustering)"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        let n = &scene.numerics;
        let l0 = n.particle_spacing_m;
        builder.world.insert_resource(StabilityLimits {
            max_particle_courant: n.max_particle_courant_number,
            max_speed: n.max_speed_over_sound_speed * n.sound_speed_m_s,
            spacing: l0,
            max_wall_penetration: n.max_wall_penetration_factor * l0,
            wall_thickness: (n.wall_layers + n.dummy_layers) as f64 * l0,
            min_pair_distance: n.min_pair_distance_factor * l0,
        });
        builder.world.insert_resource(WallLines(
            scene
                .walls
                .iter()
                .map(|w| w.points.iter().map(|&p| vector(p)).collect())
                .collect(),
        ));
        // Until the first check: nothing inside a wall, no pair within the search.
        builder.world.insert_resource(PlacementMargins {
            max_wall_penetration: 0.0,
            min_pair_distance: l0,
        });
        builder
            .add_metric("max_wall_penetration_over_l0")
            .add_metric("min_pair_distance_over_l0");
        builder
            .add_systems(
                Stage::Check,
                (check_speed_bounds, check_particle_placement)
                    .chain()
                    .after(check_finite_state)
                    .after(remove_escaped_particles),
            )
            .add_systems(Stage::Measure, measure_margins);
    }
}

/// System: the placement margins of the last step, in `l0`.
pub fn measure_margins(
    margins: Res<PlacementMargins>,
    limits: Res<StabilityLimits>,
    mut metrics: ResMut<Metrics>,
) {
    let l0 = limits.spacing;
    metrics.set(
        "max_wall_penetration_over_l0",
        margins.max_wall_penetration / l0,
    );
    metrics.set("min_pair_distance_over_l0", margins.min_pair_distance / l0);
}
