//! Effect `stability_monitor`: stops an unstable run with a diagnosis.

use bevy_ecs::prelude::*;

use crate::metrics::Metrics;
use crate::plugin::{EffectParameters, ParameterSection, Plugin, SimulationBuilder};
use crate::schedule::Stage;
use scour_systems::boundaries::domain::remove_escaped_particles;
use scour_systems::health::{
    PlacementMargins, StabilityLimits, WallBand, WallLines, check_finite_state,
    check_particle_placement, check_periodic_domain_kept, check_speed_bounds,
};
use scour_systems::time_step::{TimeStepBounds, TimeStepControl, choose_time_step};

/// `stability_monitor`: stops the run with a diagnosis when a particle breaks the
/// particle Courant bound, runs away, lies inside a wall, clusters with another or
/// leaves a periodic domain (beside the core's finiteness check); records the margins
/// as metrics.
pub struct StabilityMonitorEffect;

impl Plugin for StabilityMonitorEffect {
    fn effect(&self) -> &'static str {
        "stability_monitor"
    }
    fn summary(&self) -> &'static str {
        "stops an unstable run with a diagnosis (Courant bound, runaway speed, wall penetration, clustering, water leaving a periodic domain)"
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
            wall_thickness: n.wall_band_m(),
            min_pair_distance: n.min_pair_distance_factor * l0,
        });
        let lines: Vec<Vec<_>> = scene.wall_polylines();
        let wall_thickness = n.wall_band_m();
        // The particles farther than this from the band at a neighbour build are not
        // measured until one moves that far: the builds come when one has moved half
        // the skin, and the headroom of a spacing covers the corrector's move after
        // the last staleness test.
        let travel = (1.0 + n.neighbor_skin_factor) * l0;
        let band = WallBand::new(&lines, wall_thickness, travel);
        builder.world.insert_resource(WallLines { lines, band });
        // Until the first check: nothing inside a wall, no pair within the search.
        builder.world.insert_resource(PlacementMargins {
            max_wall_penetration: 0.0,
            min_pair_distance: l0,
        });
        builder
            .checkpoint::<PlacementMargins>()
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
        // Only a periodic domain keeps everything in: elsewhere what leaves is counted.
        if crate::periodic::period_of(scene).is_some() {
            builder.add_systems(
                Stage::Check,
                check_periodic_domain_kept
                    .after(check_finite_state)
                    .before(remove_escaped_particles),
            );
        }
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

/// `parameters: {"adaptive_time_step": (...)}`: the constants of the bounds.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveTimeStepParameters {
    /// Acoustic Courant number `C_a` of `(c + |u|max) Δt / l0`.
    pub courant_number: f64,
    /// Particle Courant number `C_u` of `|u|max Δt / l0`.
    pub particle_courant_number: f64,
    /// Diffusion number `D` of `ν Δt / l0²`.
    pub diffusion_number: f64,
    /// The run stops when the bounds ask for a shorter step than this (s).
    pub min_time_step_s: f64,
}

impl Default for AdaptiveTimeStepParameters {
    fn default() -> Self {
        Self {
            courant_number: 0.2,
            particle_courant_number: 0.25,
            diffusion_number: 0.2,
            min_time_step_s: 1e-7,
        }
    }
}

impl EffectParameters for AdaptiveTimeStepParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        for (field, x) in [
            ("courant_number", self.courant_number),
            ("particle_courant_number", self.particle_courant_number),
            ("diffusion_number", self.diffusion_number),
            ("min_time_step_s", self.min_time_step_s),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err((field, format!("must be positive, got {x}")));
            }
        }
        Ok(())
    }
}

/// `adaptive_time_step`: each step's `Δt` from the acoustic and particle Courant, the
/// viscous and the DEM-contact bounds, at most the scene's `time_step_s`
/// ([`scour_systems::time_step`]); the run stops below `min_time_step_s`.
pub struct AdaptiveTimeStepEffect;

impl Plugin for AdaptiveTimeStepEffect {
    fn effect(&self) -> &'static str {
        "adaptive_time_step"
    }
    fn summary(&self) -> &'static str {
        "each step's dt from the Courant, viscous and DEM-contact bounds, capped by time_step_s"
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<AdaptiveTimeStepParameters>())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: AdaptiveTimeStepParameters = builder.parameters();
        let scene = builder.scene;
        let n = &scene.numerics;
        // The DEM sub-steps are fixed at build for the scene's step: a shorter step
        // only shortens them, so the DEM bound is n_sub t_c / N_c.
        let dem_limit = builder
            .world
            .get_resource::<scour_systems::dem::DemState>()
            .map_or(f64::INFINITY, |dem| {
                let sand = scene
                    .materials
                    .sand
                    .as_ref()
                    .expect("grains have a material");
                let timing =
                    super::dem_timing(&dem.properties, sand.steps_per_contact, n.time_step_s);
                timing.substeps as f64 * timing.grain_contact_s.min(timing.wall_contact_s)
                    / sand.steps_per_contact as f64
            });
        builder.world.insert_resource(TimeStepBounds {
            spacing: n.particle_spacing_m,
            sound_speed: n.sound_speed_m_s,
            kinematic_viscosity: scene.materials.water.kinematic_viscosity_m2_s,
            acoustic_courant: parameters.courant_number,
            particle_courant: parameters.particle_courant_number,
            diffusion_number: parameters.diffusion_number,
            dem_limit,
            max_time_step: n.time_step_s,
            min_time_step: parameters.min_time_step_s,
        });
        builder.world.insert_resource(TimeStepControl {
            next_dt: n
                .time_step_s
                .min(parameters.courant_number * n.particle_spacing_m / n.sound_speed_m_s),
        });
        builder.checkpoint::<TimeStepControl>().add_systems(
            Stage::Check,
            choose_time_step
                .after(check_finite_state)
                .after(remove_escaped_particles)
                .after(check_speed_bounds)
                .after(check_particle_placement),
        );
    }
}
