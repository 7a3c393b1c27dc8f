//! Effect `uniform_flow_metrics`: the measurements of a uniform open-channel flow in a
//! periodic channel (see [`scour_systems::uniform_flow`] for the definitions), as
//! metrics columns every output, and the time-averaged velocity profile in
//! `DIR/velocity_profile.csv` (`y_above_bed_m, u_m_s, samples`), rewritten at every
//! output so that an interrupted run leaves a complete one.
//!
//! | column | quantity |
//! |---|---|
//! | `flow_depth_m` | free surface − bed surface |
//! | `depth_averaged_velocity_m_s` | mean `u_x` of the water |
//! | `bed_shear_stress_pa` | `ρ g_x h` |
//! | `wall_shear_on_water_pa` | the walls' along-channel force on the water per bed area, from its momentum balance since the last output |
//! | `shields_number` | `τ_b / (ρ R g d)` |
//! | `bed_grain_shear_pa` | the coupling's along-channel force on the bed-bound grains per `L d` |
//! | `released_grain_shear_pa` | the same on the grains off the bed (with `fluid_force_reaction`, the water's loss to them) |
//! | `bedload_flux_m2_s`, `bedload_number` | `q_s`, `q*` of the grains off the bed |
//! | `bed_bound_bedload_number` | `q*` of the grains still bed-bound (rolling in contact with the bed, or creeping) |
//!
//! The rows from `bed_grain_shear_pa` on need sand (the coupling's, `drag`); `parameters:
//! {"uniform_flow_metrics": (averaging_from_s: 2.0)}` sets when the profile's
//! average starts (at the start by default).

use std::fmt::Write;

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::metrics::Metrics;
use crate::plugin::{EffectParameters, ParameterSection, Plugin, SceneContext, SimulationBuilder};
use crate::run_info::OutputDirectory;
use crate::schedule::Stage;
use scour_systems::clock::StepClock;
use scour_systems::dem::DemState;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Real;
use scour_systems::uniform_flow::{
    ChannelBins, VelocityProfile, bed_bound_flux, bed_surface, bedload_flux, bedload_number,
    free_surface, momentum_balance_shear, shields_number, water_velocity_sum,
};

/// `parameters: {"uniform_flow_metrics": (...)}`.
#[derive(Resource, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UniformFlowParameters {
    /// Simulated time (s) from which the velocity profile is averaged (from the
    /// start by default): the end of the flow's spin-up.
    #[serde(default)]
    pub averaging_from_s: Real,
}

impl EffectParameters for UniformFlowParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        let t = self.averaging_from_s;
        if t.is_finite() && t >= 0.0 {
            Ok(())
        } else {
            Err(("averaging_from_s", format!("must be ≥ 0, got {t}")))
        }
    }
}

/// The constants of the measurements and their running state.
#[derive(Resource, Clone, Debug, Serialize, Deserialize)]
pub struct UniformFlow {
    bins: ChannelBins,
    spacing: Real,
    density: Real,
    along_channel_gravity: Real,
    gravity: Real,
    /// Grain diameter (m) and submerged specific gravity `R`, with sand.
    sand: Option<(Real, Real)>,
    averaging_from_s: Real,
    /// Time (s) and `Σ u_x` (m/s) of the water at the last output.
    last: Option<(Real, Real)>,
    /// The time-averaged profile.
    pub profile: VelocityProfile,
}

/// `uniform_flow_metrics`.
pub struct UniformFlowMetricsEffect;

impl Plugin for UniformFlowMetricsEffect {
    fn effect(&self) -> &'static str {
        "uniform_flow_metrics"
    }
    fn summary(&self) -> &'static str {
        "depth, velocity, bed shear, Shields number, bedload (metrics) and velocity_profile.csv of a periodic channel"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["periodic_x"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<UniformFlowParameters>())
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.scene.fluids.is_empty() {
            return Err("effect `uniform_flow_metrics` needs water".into());
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: UniformFlowParameters = builder.parameters();
        let scene = builder.scene;
        let l0 = scene.numerics.particle_spacing_m;
        let (x0, length) = crate::periodic::period_of(scene).expect("periodic_x is required");
        let water = scene.materials.water.density_kg_m3;
        // The paper's buoyancy: the grain's density is its specific gravity in water,
        // so `m g` is its submerged weight and `R = ρ_s / ρ` as the model weighs it.
        let sand = scene.materials.sand.as_ref().map(|s| {
            let density = crate::effects::sand_properties(s, water).density;
            (s.diameter_m, density / water)
        });
        let (gx, gy) = scene.gravity_m_s2;
        builder.world.insert_resource(UniformFlow {
            bins: ChannelBins {
                x_min: x0,
                width: l0,
                bins: (length / l0).round() as usize,
            },
            spacing: l0,
            density: water,
            along_channel_gravity: gx,
            gravity: gx.hypot(gy),
            sand,
            averaging_from_s: parameters.averaging_from_s,
            last: None,
            profile: VelocityProfile::new(l0),
        });
        builder.checkpoint::<UniformFlow>();
        for column in [
            "flow_depth_m",
            "depth_averaged_velocity_m_s",
            "bed_shear_stress_pa",
            "wall_shear_on_water_pa",
            "shields_number",
        ] {
            builder.add_metric(column);
        }
        if sand.is_some() {
            for column in [
                "bed_grain_shear_pa",
                "released_grain_shear_pa",
                "bedload_flux_m2_s",
                "bedload_number",
                "bed_bound_bedload_number",
            ] {
                builder.add_metric(column);
            }
        }
        builder
            .add_systems(Stage::Measure, measure_uniform_flow)
            .add_systems(Stage::Record, write_velocity_profile);
    }
}

/// System: the columns of the table in this module's documentation, and the
/// profile's samples once its average has started.
pub fn measure_uniform_flow(
    particles: Res<ParticleBuffers>,
    dem: Option<Res<DemState>>,
    clock: Res<StepClock>,
    mut flow: ResMut<UniformFlow>,
    mut metrics: ResMut<Metrics>,
) {
    let flow = &mut *flow;
    let length = flow.bins.length();
    let diameter = flow.sand.map(|(d, _)| d);
    let surface = free_surface(&particles, &flow.bins, flow.spacing);
    let bed = match diameter {
        Some(d) => bed_surface(&particles, &flow.bins, d),
        None => Real::NAN,
    };
    // Without a bed of grains the depth is the water's area per unit length.
    let (sum, count) = water_velocity_sum(&particles);
    let depth = if bed.is_finite() {
        surface - bed
    } else {
        count as Real * flow.spacing * flow.spacing / length
    };
    let tau = momentum_balance_shear(flow.density, flow.along_channel_gravity, depth);
    metrics.set("flow_depth_m", depth);
    metrics.set("depth_averaged_velocity_m_s", sum.x / count.max(1) as Real);
    metrics.set("bed_shear_stress_pa", tau);
    let mass = flow.density * flow.spacing * flow.spacing;
    let wall_shear = flow.last.map_or(Real::NAN, |(t, last_sum)| {
        let dt = clock.time_s - t;
        mass * (count as Real * flow.along_channel_gravity - (sum.x - last_sum) / dt) / length
    });
    metrics.set("wall_shear_on_water_pa", wall_shear);
    flow.last = Some((clock.time_s, sum.x));
    if let Some((d, r)) = flow.sand {
        metrics.set(
            "shields_number",
            shields_number(tau, flow.density, r, flow.gravity, d),
        );
        // The coupling's along-channel force on the bed-bound grains and on the others.
        let (bed_force, released_force) = dem.map_or((Real::NAN, Real::NAN), |dem| {
            let along = |bound: bool| {
                dem.slot_of_grain
                    .iter()
                    .zip(&dem.external_force)
                    .filter(|(slot, _)| {
                        **slot != scour_systems::dem::NO_SLOT
                            && particles.bed_bound[**slot as usize] == bound
                    })
                    .map(|(_, force)| force.x)
                    .sum::<Real>()
            };
            (along(true), along(false))
        });
        metrics.set("bed_grain_shear_pa", bed_force / (length * d));
        metrics.set("released_grain_shear_pa", released_force / (length * d));
        let q = bedload_flux(&particles, d, length);
        metrics.set("bedload_flux_m2_s", q);
        metrics.set("bedload_number", bedload_number(q, r, flow.gravity, d));
        let bound = bed_bound_flux(&particles, d, length);
        metrics.set(
            "bed_bound_bedload_number",
            bedload_number(bound, r, flow.gravity, d),
        );
    } else {
        metrics.set("shields_number", Real::NAN);
    }
    if clock.time_s >= flow.averaging_from_s - 1e-12 {
        flow.profile
            .add(&particles, if bed.is_finite() { bed } else { 0.0 });
    }
}

/// System: rewrites `DIR/velocity_profile.csv` from the samples so far.
pub fn write_velocity_profile(flow: Res<UniformFlow>, directory: Option<Res<OutputDirectory>>) {
    let Some(directory) = directory else { return };
    let mut text = String::from("y_above_bed_m,u_m_s,samples\n");
    for (y, u, n) in flow.profile.rows() {
        let _ = writeln!(text, "{y},{u},{n}");
    }
    let path = directory.0.join("velocity_profile.csv");
    // Whole or not at all: written beside, then renamed over the last one.
    let partial = directory.0.join("velocity_profile.csv.partial");
    if let Err(e) = std::fs::write(&partial, text).and_then(|()| std::fs::rename(&partial, &path)) {
        eprintln!("warning: cannot write {}: {e}", path.display());
    }
}
