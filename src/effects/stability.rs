//! Effect `stability_monitor`: stops an unstable run with a diagnosis.

use bevy_ecs::prelude::*;

use crate::plugin::{Plugin, SimulationBuilder};
use crate::schedule::Stage;
use scour_systems::health::{StabilityLimits, check_finite_state, check_speed_bounds};

/// `stability_monitor`: stops the run with a diagnosis when a particle breaks the
/// particle Courant bound or runs away (beside the core's finiteness check).
pub struct StabilityMonitorEffect;

impl Plugin for StabilityMonitorEffect {
    fn effect(&self) -> &'static str {
        "stability_monitor"
    }
    fn summary(&self) -> &'static str {
        "stops an unstable run with a diagnosis (particle Courant bound, runaway speed)"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let n = &builder.scene.numerics;
        builder.world.insert_resource(StabilityLimits {
            max_particle_courant: n.max_particle_courant_number,
            max_speed: n.max_speed_over_sound_speed * n.sound_speed_m_s,
            spacing: n.particle_spacing_m,
        });
        builder.add_systems(Stage::Check, check_speed_bounds.after(check_finite_state));
    }
}
