//! Effects `dem_contacts` (the DEM of the sand, eqs. 3–4, 13–15, and its constants)
//! and `rolling_resistance` (model C of Ai et al. 2011).

use bevy_ecs::prelude::*;

use crate::metrics::Metrics;
use serde::{Deserialize, Serialize};

use crate::plugin::{EffectParameters, ParameterSection, Plugin, SceneContext, SimulationBuilder};
use crate::scene::{ContactLaw, Sand};
use crate::schedule::Stage;
use scour_systems::components::ParticleId;
use scour_systems::components::Phase;
use scour_systems::dem::AngularVelocity;
use scour_systems::dem::ai2011_rolling_resistance::RollingResistance;
use scour_systems::dem::linear_spring_dashpot::{
    ContactConstants, constants_from_damping_ratio, contact_duration, damping_ratio,
    no_pull_restitution, stiffness_for_duration,
};
use scour_systems::dem::{
    DemState, NO_SLOT, SandProperties, damping_ratio_of, grain_energies, step_sand, wall_segments,
};
use scour_systems::gravity::Gravity;
use scour_systems::neighbors::NeighborGrid;
use scour_systems::neighbors::update_neighbor_grid;
use scour_systems::parallel::deterministic_sum;
use scour_systems::particles::{ParticleBuffers, gather_particles, scatter_particles};
use scour_systems::real::Vector;

/// `dem_contacts`: the sand's DEM (eqs. 3–4, 13–15), sub-stepped inside the fluid step.
pub struct DemContactsEffect;

/// The scene's sand material and its properties; the `dem_contacts` check has made
/// sure there is one.
fn scene_sand(scene: &crate::scene::Scene) -> (&Sand, SandProperties) {
    let sand = scene
        .materials
        .sand
        .as_ref()
        .expect("checked by dem_contacts: the scene has grains");
    (
        sand,
        sand_properties(sand, scene.materials.water.density_kg_m3),
    )
}

/// Sand properties and contact constants of a scene's sand material.
pub fn sand_properties(sand: &Sand, water_density: f64) -> SandProperties {
    // Validated: exactly one of the two is given.
    let density = sand
        .density_kg_m3
        .unwrap_or_else(|| sand.specific_gravity_in_water.unwrap_or(1.0) * water_density);
    let (mass, inertia) = SandProperties::sphere(sand.diameter_m, density);
    let (grain_mass, wall_mass) = (0.5 * mass, mass);
    let mu = sand.friction_coefficient;
    let (grain, wall) = match sand.contact {
        ContactLaw::Restitution {
            restitution_coefficient,
            contact_duration_s,
            poisson_ratio,
        } => {
            let zeta = damping_ratio(restitution_coefficient);
            let kn = stiffness_for_duration(grain_mass, contact_duration_s, zeta);
            (
                constants_from_damping_ratio(grain_mass, kn, zeta, poisson_ratio, mu),
                constants_from_damping_ratio(wall_mass, kn, zeta, poisson_ratio, mu),
            )
        }
        ContactLaw::Stiffness {
            restitution_coefficient,
            normal_stiffness_n_m,
            poisson_ratio,
        } => {
            let zeta = damping_ratio(restitution_coefficient);
            (
                constants_from_damping_ratio(
                    grain_mass,
                    normal_stiffness_n_m,
                    zeta,
                    poisson_ratio,
                    mu,
                ),
                constants_from_damping_ratio(
                    wall_mass,
                    normal_stiffness_n_m,
                    zeta,
                    poisson_ratio,
                    mu,
                ),
            )
        }
        ContactLaw::Direct {
            normal_stiffness_n_m,
            tangential_stiffness_n_m,
            normal_damping_n_s_m,
            tangential_damping_n_s_m,
        } => {
            let constants = ContactConstants {
                normal_stiffness: normal_stiffness_n_m,
                tangential_stiffness: tangential_stiffness_n_m,
                normal_damping: normal_damping_n_s_m,
                tangential_damping: tangential_damping_n_s_m,
                friction: mu,
            };
            (constants, constants)
        }
    };
    SandProperties {
        diameter: sand.diameter_m,
        density,
        mass,
        inertia,
        grain,
        wall,
    }
}

/// What `scour check` reports of the DEM.
#[derive(Clone, Copy, Debug)]
pub struct DemTiming {
    /// Grain–grain contact duration, touch to zero force (s).
    pub grain_contact_s: f64,
    /// Grain–wall contact duration (s).
    pub wall_contact_s: f64,
    /// DEM step (s).
    pub dem_step_s: f64,
    /// DEM sub-steps per fluid step.
    pub substeps: u32,
    /// Damping ratio and effective (no-pull) restitution of grain–grain contacts.
    pub grain_zeta_restitution: (f64, f64),
    /// The same for grain–wall contacts.
    pub wall_zeta_restitution: (f64, f64),
}

/// Contact durations and the sub-stepping of a sand material for a fluid step `dt`.
pub fn dem_timing(properties: &SandProperties, steps_per_contact: u32, dt: f64) -> DemTiming {
    let duration = |c: &ContactConstants, m: f64| {
        let zeta = damping_ratio_of(c.normal_stiffness, c.normal_damping, m).min(0.999_999);
        (
            contact_duration(m, c.normal_stiffness, zeta),
            zeta,
            no_pull_restitution(zeta),
        )
    };
    let (grain_contact_s, gz, ge) = duration(&properties.grain, 0.5 * properties.mass);
    let (wall_contact_s, wz, we) = duration(&properties.wall, properties.mass);
    let longest_step = grain_contact_s.min(wall_contact_s) / steps_per_contact as f64;
    let substeps = (dt / longest_step).ceil().max(1.0) as u32;
    DemTiming {
        grain_contact_s,
        wall_contact_s,
        dem_step_s: dt / substeps as f64,
        substeps,
        grain_zeta_restitution: (gz, ge),
        wall_zeta_restitution: (wz, we),
    }
}

impl Plugin for DemContactsEffect {
    fn effect(&self) -> &'static str {
        "dem_contacts"
    }
    fn summary(&self) -> &'static str {
        "DEM of the sand: spring-dashpot contacts with slider and history (eqs. 3-4, 13-15)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.count(Phase::Solid) == 0 {
            return Err(
                "effect `dem_contacts` needs sand grains (add a sand bed or grains)".into(),
            );
        }
        if scene.scene.settling.is_some() && !scene.scene.effects.iter().any(|e| e == "gravity") {
            return Err("settling needs the `gravity` effect as well".into());
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        let (sand, properties) = scene_sand(scene);
        let timing = dem_timing(
            &properties,
            sand.steps_per_contact,
            scene.numerics.time_step_s,
        );
        let polylines: Vec<Vec<Vector>> = scene.wall_polylines();
        let (ids, phases): (Vec<u32>, Vec<Phase>) = {
            let mut query = builder.world.query::<(&ParticleId, &Phase)>();
            query
                .iter(builder.world)
                .map(|(id, phase)| (id.0, *phase))
                .unzip()
        };
        builder.world.insert_resource(DemState::new(
            properties,
            timing.substeps,
            wall_segments(&polylines),
            &ids,
            &phases,
        ));
        builder
            .checkpoint::<DemState>()
            .checkpoint_component::<AngularVelocity>();
        for column in SAND_COLUMNS {
            builder.add_metric(column);
        }
        builder
            .add_systems(Stage::DemContacts, step_sand)
            .add_systems(Stage::Measure, measure_sand)
            .add_settle_systems(
                (
                    gather_particles,
                    update_neighbor_grid,
                    step_sand,
                    scatter_particles,
                )
                    .chain(),
            );
    }
}

/// Metrics columns of the sand.
pub const SAND_COLUMNS: [&str; 5] = [
    "contact_count",
    "max_overlap_over_diameter",
    "solid_kinetic_energy_j",
    "solid_rotational_energy_j",
    "solid_potential_energy_j",
];

/// System: contact count, largest overlap over the diameter, and the grains' kinetic
/// energies of translation and rotation and potential energy `−m g·x` (J, spheres).
pub fn measure_sand(
    particles: Res<ParticleBuffers>,
    neighbors: Res<NeighborGrid>,
    mut dem: ResMut<DemState>,
    gravity: Option<Res<Gravity>>,
    mut metrics: ResMut<Metrics>,
) {
    // A measurement before this one (probes) may have re-sorted the buffers.
    dem.follow_grid(&particles, &neighbors);
    let g = gravity.map_or(Vector::ZERO, |g| g.0);
    let slots = &dem.slot_of_grain;
    let height = deterministic_sum(slots.len(), |k| {
        if slots[k] == NO_SLOT {
            0.0
        } else {
            -g.dot(particles.position[slots[k] as usize])
        }
    });
    metrics.set("solid_potential_energy_j", dem.properties.mass * height);
    let (translation, rotation) = grain_energies(&particles, &dem);
    let overlap = dem.max_overlap.iter().copied().fold(0.0, f64::max);
    metrics.set("contact_count", dem.contact_count() as f64);
    metrics.set(
        "max_overlap_over_diameter",
        overlap / dem.properties.diameter,
    );
    metrics.set("solid_kinetic_energy_j", translation);
    metrics.set("solid_rotational_energy_j", rotation);
}

/// `parameters: {"rolling_resistance": (coefficient: 1.0, damping_ratio: 0.3)}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RollingResistanceParameters {
    /// Rolling resistance coefficient `μ_r` (dimensionless): the limit torque is
    /// `μ_r R* |F_n|`, and a grain on a wall rests on slopes up to `tan θ = μ_r`.
    pub coefficient: f64,
    /// Rolling damping ratio `η_r` (dimensionless, 0 to 1) of the dashpot
    /// `C_r = 2 η_r √(I_r k_r)`.
    pub damping_ratio: f64,
}

impl Default for RollingResistanceParameters {
    fn default() -> Self {
        // μ_r: the value at which scenes/angle_of_repose.ron's pile of the weir's 5 mm
        // grains (μ = 0.5, restitution 0.1) stands at the angle of repose of sand,
        // 30–35° (33.4° over three packings; 26° at 0.8, 5.5° at 0:
        // tests/rolling_resistance.rs). It is the largest the model admits: the lever
        // μ_r R* of the limit torque reaches the effective radius itself. Equal discs
        // in a plane need it, where angular sand holds its slope by its shape. η_r: a
        // resting grain's rolling oscillation dies within a few periods (the incline
        // test) without slowing the rolling above the threshold, which the dashpot
        // does not touch (Ai's f = 0).
        Self {
            coefficient: ROLLING_COEFFICIENT_FOR_REPOSE,
            damping_ratio: 0.3,
        }
    }
}

/// The default `μ_r`, calibrated on `scenes/angle_of_repose.ron`.
pub const ROLLING_COEFFICIENT_FOR_REPOSE: f64 = 1.0;

impl EffectParameters for RollingResistanceParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.coefficient.is_finite() && (0.0..=1.0).contains(&self.coefficient)) {
            return Err((
                "coefficient",
                format!(
                    "must lie in [0, 1] (dimensionless: the limit torque's lever mu_r R* cannot exceed the effective radius R*), got {}",
                    self.coefficient
                ),
            ));
        }
        if !(self.damping_ratio.is_finite() && (0.0..=1.0).contains(&self.damping_ratio)) {
            return Err((
                "damping_ratio",
                format!(
                    "must lie in [0, 1] (dimensionless), got {}",
                    self.damping_ratio
                ),
            ));
        }
        Ok(())
    }
}

/// `rolling_resistance`: a rolling spring, limit and dashpot at every grain contact
/// ([`scour_systems::dem::ai2011_rolling_resistance`]), so that the sand holds a slope.
pub struct RollingResistanceEffect;

/// The rolling resistance of a scene's sand for `parameters`.
pub fn rolling_resistance(
    properties: &SandProperties,
    parameters: &RollingResistanceParameters,
) -> RollingResistance {
    RollingResistance::for_equal_spheres(
        properties.diameter,
        properties.mass,
        properties.inertia,
        properties.grain.normal_stiffness,
        properties.wall.normal_stiffness,
        parameters.coefficient,
        parameters.damping_ratio,
    )
}

impl Plugin for RollingResistanceEffect {
    fn effect(&self) -> &'static str {
        "rolling_resistance"
    }
    fn summary(&self) -> &'static str {
        "rolling resistance at grain contacts: elastic-plastic spring-dashpot (Ai et al. 2011, model C)"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["dem_contacts"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<RollingResistanceParameters>())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: RollingResistanceParameters = builder.parameters();
        let (_, properties) = scene_sand(builder.scene);
        // A constant of the scene; its run state (each contact's spring torque) lives
        // in the DEM's contact histories, which dem_contacts checkpoints.
        builder
            .world
            .insert_resource(rolling_resistance(&properties, &parameters));
    }
}
