//! The engine core and the built-in effects, registered through the public plug-in
//! API like any researcher's plug-in.
//!
//! | effect | systems | stage |
//! |---|---|---|
//! | (core) | `gather_particles`, `update_neighbor_grid`, `predict_fluid`, `check_finite_state`, `scatter_particles`, `measure_state`, `measure_probes` | every stage it names |
//! | `gravity` | `apply_gravity` | body forces |
//! | `viscosity` | `apply_viscosity` (eq. 12) | viscous forces |
//! | `emps_pressure` | `solve_pressure` (eqs. 8–11) | pressure |
//! | `stability_monitor` | `check_speed_bounds` (particle Courant bound, runaway speed) | check |
//! | `bed_as_wall` | (bed-bound grains are walls for the water, eq. 8 scaling `n0/ns0`) | gather |
//! | `drag`, `lift`, `near_bed_correction` | `transfer_fluid_forces` (eqs. 16–21) | fluid-force transfer |
//! | `bed_release` | `release_from_bed`, `measure_bed` | bed release, measure |
//! | `inflow` | `feed_inflow` | integrate |
//! | `outflow` | `drain_outflow` | integrate |
//! | `scour_metrics` | `measure_scour`, `write_bed_profile` (see [`crate::scour_outputs`]) | measure, record |
//! | `recorder` | `record_frame`, `finish_recording` (see [`crate::recorder`]) | record, finish |
//! | `dem_contacts` | `gather_spin`, `step_sand` (eqs. 3–4, 13–15), `scatter_spin`, `measure_sand` | gather, DEM contacts, scatter, measure |

use bevy_ecs::prelude::*;

use crate::measure::{ProbeSet, measure_probes, measure_state};
use crate::metrics::Metrics;
use crate::plugin::{Plugin, Registry, SceneContext, SimulationBuilder};
use crate::scene::vector;
use crate::scene::{ContactLaw, Sand};
use crate::schedule::Stage;
use crate::setup::STANDARD_COLUMNS;
use scour_systems::boundaries::ParticleIds;
use scour_systems::boundaries::inflow::{Inflow, feed_inflow};
use scour_systems::boundaries::outflow::{Outflow, drain_outflow};
use scour_systems::clock::{Discretisation, StepClock};
use scour_systems::components::ParticleId;
use scour_systems::components::Phase;
use scour_systems::coupling::bed_release::{BedRelease, ReleaseCriterion, release_from_bed};
use scour_systems::coupling::{CouplingParameters, LocalFluidSamples, transfer_fluid_forces};
use scour_systems::dem::linear_spring_dashpot::{
    ContactConstants, constants_from_damping_ratio, contact_duration, damping_ratio,
    no_pull_restitution, stiffness_for_duration,
};
use scour_systems::dem::{
    DemState, SandProperties, damping_ratio_of, gather_spin, grain_energies, scatter_spin,
    step_sand, wall_segments,
};
use scour_systems::emps::reference::hexagonal_lattice_sum;
use scour_systems::emps::{self, EmpsParameters, ReferenceDensities};
use scour_systems::gravity::{Gravity, apply_gravity};
use scour_systems::health::{Instability, StabilityLimits, check_finite_state, check_speed_bounds};
use scour_systems::kernels::{GradientWeight, NumberDensityWeight};
use scour_systems::kernels::{SmoothWeight, Weight};
use scour_systems::neighbors::{CellGrid, NeighborGrid, update_neighbor_grid};
use scour_systems::particles::{ParticleBuffers, gather_particles, scatter_particles};
use scour_systems::real::Vector;

/// Registers the core and every built-in effect.
pub fn register_builtin(registry: &mut Registry) {
    registry
        .register_core(Core)
        .register(GravityEffect)
        .register(ViscosityEffect)
        .register(EmpsPressureEffect)
        .register(DemContactsEffect)
        .register(crate::recorder::RecorderEffect)
        .register(StabilityMonitorEffect)
        .register(BedAsWallEffect)
        .register(DragEffect)
        .register(LiftEffect)
        .register(NearBedCorrectionEffect)
        .register(BedReleaseEffect)
        .register(InflowEffect)
        .register(OutflowEffect)
        .register(crate::scour_outputs::ScourMetricsEffect);
}

fn requires_moving_particles(scene: &SceneContext, effect: &str) -> Result<(), String> {
    if scene.count(Phase::Fluid) == 0 && scene.count(Phase::Solid) == 0 {
        Err(format!(
            "effect `{effect}` needs fluid particles or sand grains, and the scene has neither"
        ))
    } else {
        Ok(())
    }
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
        let spawned = builder
            .world
            .query::<&ParticleId>()
            .iter(builder.world)
            .count() as u32;
        builder.world.insert_resource(ParticleIds { next: spawned });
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
            .add_systems(Stage::Check, check_finite_state)
            .add_systems(Stage::Scatter, scatter_particles)
            .add_systems(Stage::Measure, measure_state);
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
        builder.add_systems(Stage::Pressure, emps::solve_pressure);
    }
}

/// `dem_contacts`: the sand's DEM (eqs. 3–4, 13–15), sub-stepped inside the fluid step.
pub struct DemContactsEffect;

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
        let sand = scene
            .materials
            .sand
            .as_ref()
            .expect("checked: the scene has grains");
        let properties = sand_properties(sand, scene.materials.water.density_kg_m3);
        let timing = dem_timing(
            &properties,
            sand.steps_per_contact,
            scene.numerics.time_step_s,
        );
        let polylines: Vec<Vec<Vector>> = scene
            .walls
            .iter()
            .map(|w| w.points.iter().map(|&p| vector(p)).collect())
            .collect();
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
        for column in SAND_COLUMNS {
            builder.add_metric(column);
        }
        builder
            .add_systems(Stage::Gather, gather_spin.after(gather_particles))
            .add_systems(Stage::DemContacts, step_sand)
            .add_systems(Stage::Scatter, scatter_spin.after(scatter_particles))
            .add_systems(Stage::Measure, measure_sand)
            .add_settle_systems(
                (
                    gather_particles,
                    gather_spin,
                    update_neighbor_grid,
                    step_sand,
                    scatter_particles,
                    scatter_spin,
                )
                    .chain(),
            );
    }
}

/// Metrics columns of the sand.
pub const SAND_COLUMNS: [&str; 4] = [
    "contact_count",
    "max_overlap_over_diameter",
    "solid_kinetic_energy_j",
    "solid_rotational_energy_j",
];

/// System: contact count, largest overlap over the diameter, and the grains' kinetic
/// energies of translation and rotation (J, spheres).
pub fn measure_sand(
    particles: Res<ParticleBuffers>,
    dem: Res<DemState>,
    mut metrics: ResMut<Metrics>,
) {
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

fn requires_fluid_and_sand(scene: &SceneContext, effect: &str) -> Result<(), String> {
    requires_fluid(scene, effect)?;
    if scene.count(Phase::Solid) == 0 {
        return Err(format!(
            "effect `{effect}` needs sand grains, and the scene has none"
        ));
    }
    if !scene.scene.effects.iter().any(|e| e == "dem_contacts") {
        return Err(format!(
            "effect `{effect}` needs the `dem_contacts` effect, which moves the grains"
        ));
    }
    Ok(())
}

/// `ns0` of eq. 8: number density of a hexagonal packing of the scene's grains at the
/// number-density radius.
pub fn packed_number_density(scene: &crate::scene::Scene) -> f64 {
    let l0 = scene.numerics.particle_spacing_m;
    let weight = NumberDensityWeight {
        re: scene.numerics.number_density_radius_factor * l0,
    };
    let diameter = scene.materials.sand.as_ref().map_or(l0, |s| s.diameter_m);
    hexagonal_lattice_sum(diameter, weight.re, |r| weight.weight(r))
}

/// `bed_as_wall`: bed-bound grains are wall particles for the water, their number
/// density scaled by `n0/ns0` so that the packed bed looks as dense as a lattice wall
/// (eq. 8).
pub struct BedAsWallEffect;

impl Plugin for BedAsWallEffect {
    fn effect(&self) -> &'static str {
        "bed_as_wall"
    }
    fn summary(&self) -> &'static str {
        "bed-bound grains are walls for the water, scaled by n0/ns0 (eq. 8)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid_and_sand(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let n0 = builder.world.resource::<EmpsParameters>().reference.n0;
        let ns0 = packed_number_density(builder.scene);
        let mut particles = builder.world.resource_mut::<ParticleBuffers>();
        particles.bed_is_wall = true;
        particles.bed_density_scale = n0 / ns0;
    }
}

/// Adds the fluid-force transfer once, for whichever of `drag`, `lift` and
/// `near_bed_correction` is built first, and returns its parameters.
fn coupling<'a>(builder: &'a mut SimulationBuilder) -> Mut<'a, CouplingParameters> {
    if !builder.world.contains_resource::<CouplingParameters>() {
        let scene = builder.scene;
        let l0 = scene.numerics.particle_spacing_m;
        let water = &scene.materials.water;
        builder.world.insert_resource(CouplingParameters {
            drag: false,
            lift: false,
            near_bed_correction: false,
            lift_coefficient: scene.coupling.lift_coefficient,
            fluid_density: water.density_kg_m3,
            kinematic_viscosity: water.kinematic_viscosity_m2_s,
            velocity_weight: SmoothWeight {
                re: scene.coupling.fluid_velocity_radius_factor * l0,
            },
            density_weight: NumberDensityWeight {
                re: scene.numerics.number_density_radius_factor * l0,
            },
            packed_number_density: packed_number_density(scene),
        });
        builder.world.insert_resource(LocalFluidSamples::default());
        builder.add_systems(Stage::FluidForceTransfer, transfer_fluid_forces);
    }
    builder.world.resource_mut::<CouplingParameters>()
}

/// `drag`: Schiller–Naumann drag on the grains (eqs. 16–17, 19–20).
pub struct DragEffect;

impl Plugin for DragEffect {
    fn effect(&self) -> &'static str {
        "drag"
    }
    fn summary(&self) -> &'static str {
        "Schiller-Naumann drag on the grains (eqs. 16-17, fluid velocity eqs. 19-20)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid_and_sand(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        coupling(builder).drag = true;
    }
}

/// `lift`: lift on the grains, perpendicular to the relative velocity, away from the
/// bed (eq. 18).
pub struct LiftEffect;

impl Plugin for LiftEffect {
    fn effect(&self) -> &'static str {
        "lift"
    }
    fn summary(&self) -> &'static str {
        "lift on the grains, C_L = 0.2, perpendicular to the relative velocity (eq. 18)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid_and_sand(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        coupling(builder).lift = true;
    }
}

/// `near_bed_correction`: eq. 21 on the fluid velocity of grains at the bed.
pub struct NearBedCorrectionEffect;

impl Plugin for NearBedCorrectionEffect {
    fn effect(&self) -> &'static str {
        "near_bed_correction"
    }
    fn summary(&self) -> &'static str {
        "bed-tangential fluid velocity at a bed grain scaled by n_s/ns0 (eq. 21)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid_and_sand(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        coupling(builder).near_bed_correction = true;
    }
}

/// `bed_release`: bed-bound grains that have moved more than a fraction of their
/// diameter from rest leave the bed (and stop being walls for the water).
pub struct BedReleaseEffect;

impl Plugin for BedReleaseEffect {
    fn effect(&self) -> &'static str {
        "bed_release"
    }
    fn summary(&self) -> &'static str {
        "bed-bound grains that lose contact with the bed (or move a fraction of d) leave it"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.count(Phase::Solid) == 0
            || !scene.scene.effects.iter().any(|e| e == "dem_contacts")
        {
            return Err(
                "effect `bed_release` needs sand grains and the `dem_contacts` effect".into(),
            );
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let criterion = match builder.scene.coupling.release {
            crate::scene::Release::ContactLoss => ReleaseCriterion::ContactLoss,
            crate::scene::Release::Displacement { fraction } => {
                ReleaseCriterion::Displacement(fraction)
            }
        };
        builder.world.insert_resource(BedRelease {
            criterion,
            rest_position: Vec::new(),
            released_total: 0,
        });
        builder
            .add_metric("n_bed_bound")
            .add_metric("n_released_total");
        builder
            .add_systems(Stage::BedRelease, release_from_bed)
            .add_systems(Stage::Measure, measure_bed);
    }
}

/// System: grains still in the bed, and grains released so far.
pub fn measure_bed(
    particles: Res<ParticleBuffers>,
    release: Res<BedRelease>,
    mut metrics: ResMut<Metrics>,
) {
    let bed_bound = particles
        .phase
        .iter()
        .zip(&particles.bed_bound)
        .filter(|(phase, bed)| **phase == Phase::Solid && **bed)
        .count();
    metrics.set("n_bed_bound", bed_bound as f64);
    metrics.set("n_released_total", release.released_total as f64);
}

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
        let Some(inflow) = &scene.scene.inflow else {
            return Err(
                "effect `inflow` needs an `inflow: Some(InflowBoundary(...))` section".into(),
            );
        };
        for (field, x) in [
            ("depth_m", inflow.depth_m),
            ("unit_discharge_m2_s", inflow.unit_discharge_m2_s),
            ("buffer_length_factor", inflow.buffer_length_factor),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(format!("inflow.{field} must be positive, got {x}"));
            }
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
            b.depth_m,
            b.unit_discharge_m2_s,
            l0,
            b.buffer_length_factor * l0,
        ));
        builder.add_metric("n_inflow_total");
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
