//! Effects of the fluid–sand coupling: `bed_as_wall` (eq. 8), `drag`, `lift`,
//! `near_bed_correction` (eqs. 16–21), `fluid_force_reaction`, `bed_release`, and the
//! plug-ins `redeposition` and `bed_fluctuation`.

use bevy_ecs::prelude::*;

use super::requires_fluid;
use crate::metrics::Metrics;
use crate::plugin::{EffectParameters, ParameterSection, Plugin, SceneContext, SimulationBuilder};
use crate::schedule::Stage;
use scour_systems::components::Phase;
use scour_systems::coupling::bed_release::{BedRelease, ReleaseCriterion, release_from_bed};
use scour_systems::coupling::fluid_force_reaction::react_on_the_water;
use scour_systems::coupling::nezu1993_fluctuation::BedFluctuation;
use scour_systems::coupling::redeposition::{
    Redeposition, RestCriterion, grow_redeposited_grains, redeposit_grains,
};
use scour_systems::coupling::{CouplingParameters, LocalFluidSamples, transfer_fluid_forces};
use scour_systems::emps::EmpsParameters;
use scour_systems::emps::reference::hexagonal_lattice_sum;
use scour_systems::kernels::NumberDensityWeight;
use scour_systems::kernels::{SmoothWeight, Weight};
use scour_systems::neighbors::update_neighbor_grid;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::Real;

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

/// The weight in a water particle's number density of one bed grain at the water's
/// closest approach `(d + l0)/2`, `(n0/ns0) w((d + l0)/2)`, in units of `n0`, for the
/// grain diameter `diameter` (m) and the spacing `spacing` (m) at the scene's
/// number-density radius. Eq. 8 spreads a lattice wall's density over the grains of
/// a hexagonal bed; as the radius shrinks towards `d` (a spacing below the grain's)
/// `ns0` counts fewer and fewer grains, the scale `n0/ns0` grows without bound, and
/// one grain weighs more than the whole rest density (8 n0 at `l0 = d/2` with the
/// radius 2.1 l0: 0.16 n0 at `l0 = d`, 0.65 n0 at 0.6 d).
pub fn single_grain_weight(diameter: Real, spacing: Real, radius_factor: Real) -> Real {
    let weight = NumberDensityWeight {
        re: radius_factor * spacing,
    };
    let n0 = scour_systems::emps::reference::square_lattice_sum(spacing, weight.re, |r| {
        weight.weight(r)
    });
    let ns0 = hexagonal_lattice_sum(diameter, weight.re, |r| weight.weight(r));
    let closest = 0.5 * (diameter + spacing);
    if ns0 <= 0.0 {
        return Real::INFINITY;
    }
    (n0 / ns0) * weight.weight(closest).max(0.0) / n0
}

/// `bed_as_wall`: bed-bound grains are wall particles for the water, their number
/// density scaled by `n0/ns0` so that the packed bed looks as dense as a lattice wall
/// (eq. 8). Refused where one grain would weigh more than `n0` in the water beside
/// it ([`single_grain_weight`]): there the bed's first pressure throws the water off
/// (the open channel at `l0 = d/2` ran away at its 14th step).
pub struct BedAsWallEffect;

impl Plugin for BedAsWallEffect {
    fn effect(&self) -> &'static str {
        "bed_as_wall"
    }
    fn summary(&self) -> &'static str {
        "bed-bound grains are walls for the water, scaled by n0/ns0 (eq. 8)"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid_and_sand(scene, self.effect())?;
        let (Some(sand), numerics) = (&scene.scene.materials.sand, &scene.scene.numerics) else {
            return Ok(());
        };
        let (d, l0, factor) = (
            sand.diameter_m,
            numerics.particle_spacing_m,
            numerics.number_density_radius_factor,
        );
        let weight = single_grain_weight(d, l0, factor);
        if weight <= 1.0 {
            return Ok(());
        }
        // The finest spacing that eq. 8's scaling admits, to a hundredth of d.
        let finest = (30..=100)
            .map(|k| k as Real / 100.0 * d)
            .find(|&l| single_grain_weight(d, l, factor) <= 1.0)
            .unwrap_or(d);
        Err(format!(
            "with grains of d = {d} m and `numerics.particle_spacing_m` = {l0} m, eq. 8 scales a bed grain by n0/ns0 so far that one grain at the water's closest approach (d + l0)/2 weighs {weight:.2} n0 in its number density, more than the rest density itself: the bed's pressure would throw the water off at once. Use a spacing of at least {finest:.4} m ({:.2} d) or a larger `numerics.number_density_radius_factor`",
            finest / d
        ))
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let n0 = builder.world.resource::<EmpsParameters>().reference.n0;
        let ns0 = packed_number_density(builder.scene);
        let mut particles = builder.world.resource_mut::<ParticleBuffers>();
        particles.bed_is_wall = true;
        particles.bed_density_scale = n0 / ns0;
    }
}

/// Columns of one grain diameter over the domain, for the bed surface's slope of the
/// `WallReaction` forcing.
fn bed_columns(scene: &crate::scene::Scene) -> scour_systems::emps::eddy_viscosity::Columns {
    let width = scene
        .materials
        .sand
        .as_ref()
        .map_or(scene.numerics.particle_spacing_m, |s| s.diameter_m);
    let (lo, hi) = (scene.domain.min_m.0, scene.domain.max_m.0);
    let count = ((hi - lo) / width).ceil().max(1.0) as usize;
    scour_systems::emps::eddy_viscosity::Columns {
        x_min: lo,
        width,
        periodic: crate::periodic::period_of(scene).is_some(),
        bed: vec![0.0; count],
        surface: vec![0.0; count],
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
            bed_forcing: scene.coupling.bed_forcing,
        });
        builder.world.insert_resource(LocalFluidSamples::default());
        builder
            .world
            .insert_resource(scour_systems::coupling::BedReaction {
                filter_s: scene.coupling.bed_forcing_filter_s,
                filtered: Vec::new(),
                columns: bed_columns(scene),
                eddy: Default::default(),
                smoothing_radius: scene.coupling.bed_forcing_smoothing_d
                    * scene.materials.sand.as_ref().map_or(0.0, |s| s.diameter_m),
                exposure_weighted: scene.coupling.bed_forcing_exposure_weighted,
                smoothing: Default::default(),
            });
        builder
            .checkpoint::<LocalFluidSamples>()
            .checkpoint::<scour_systems::coupling::BedReaction>();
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

/// `fluid_force_reaction`: the water around each released grain takes the reaction
/// of the grain's drag and lift ([`scour_systems::coupling::fluid_force_reaction`];
/// the paper's coupling is one-way, and a released grain then takes momentum from
/// the flow that the flow never loses).
pub struct FluidForceReactionEffect;

impl Plugin for FluidForceReactionEffect {
    fn effect(&self) -> &'static str {
        "fluid_force_reaction"
    }
    fn summary(&self) -> &'static str {
        "the water around a released grain takes the reaction of its drag and lift (Newton's third law; not in the paper)"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["drag"]
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        requires_fluid_and_sand(scene, self.effect())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.add_systems(
            Stage::FluidForceTransfer,
            react_on_the_water.after(transfer_fluid_forces),
        );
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
            .checkpoint::<BedRelease>()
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

/// `parameters: {"redeposition": (...)}`: when a released grain counts as at rest on
/// the bed.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RedepositionParameters {
    /// Speed below which a grain is at rest (m/s).
    pub rest_speed_m_s: f64,
    /// Time it must rest on the bed before it re-joins it (s).
    pub dwell_time_s: f64,
    /// Bed contacts (bed-bound grains and walls) it must touch.
    pub min_bed_contacts: usize,
    /// Time over which a re-deposited grain grows into a full wall for the water (s).
    pub growth_time_s: f64,
    /// Growth pauses while a water particle near the grain is compressed by more than
    /// this fraction (`n > (1 + ε) n0`), and a water particle it displaces in a
    /// periodic domain is put where it compresses none beyond it.
    pub max_fluid_compression: f64,
    /// Whether the released grains at rest that a grain touches count among its bed
    /// contacts (default true: a layer of released grains resting on one another
    /// re-joins the bed; false counts bed-bound grains and walls only, as before).
    pub count_resting_grains: bool,
}

impl Default for RedepositionParameters {
    fn default() -> Self {
        // About a tenth of the settling speed of a 5 mm grain, held for a few contact
        // durations (1 ms): a grain rolling over the bed does not re-join it.
        Self {
            rest_speed_m_s: 0.02,
            dwell_time_s: 0.05,
            min_bed_contacts: 2,
            growth_time_s: 0.05,
            max_fluid_compression: 0.05,
            count_resting_grains: true,
        }
    }
}

impl EffectParameters for RedepositionParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.rest_speed_m_s.is_finite() && self.rest_speed_m_s > 0.0) {
            return Err(("rest_speed_m_s", "must be a positive speed (m/s)".into()));
        }
        if !(self.dwell_time_s.is_finite() && self.dwell_time_s >= 0.0) {
            return Err(("dwell_time_s", "must be a non-negative time (s)".into()));
        }
        if !(self.max_fluid_compression.is_finite() && self.max_fluid_compression > 0.0) {
            return Err((
                "max_fluid_compression",
                "must be a positive fraction".into(),
            ));
        }
        if !(self.growth_time_s.is_finite() && self.growth_time_s >= 0.0) {
            return Err(("growth_time_s", "must be a non-negative time (s)".into()));
        }
        if self.min_bed_contacts == 0 {
            return Err((
                "min_bed_contacts",
                "must be at least 1, or a grain re-joins the bed in mid-water".into(),
            ));
        }
        Ok(())
    }
}

/// `redeposition`: a released grain that rests on the bed re-joins it (a wall for the
/// water again, eq. 8), with hysteresis against flicker
/// ([`scour_systems::coupling::redeposition`]).
pub struct RedepositionEffect;

impl Plugin for RedepositionEffect {
    fn effect(&self) -> &'static str {
        "redeposition"
    }
    fn summary(&self) -> &'static str {
        "released grains at rest on the bed for a dwell time re-join it (not in the paper)"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["bed_release"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<RedepositionParameters>())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: RedepositionParameters = builder.parameters();
        let n0 = builder
            .world
            .get_resource::<EmpsParameters>()
            .map_or(Real::INFINITY, |e| e.reference.n0);
        builder
            .world
            .insert_resource(Redeposition::new(RestCriterion {
                rest_speed: parameters.rest_speed_m_s,
                dwell_time: parameters.dwell_time_s,
                min_bed_contacts: parameters.min_bed_contacts,
                growth_time: parameters.growth_time_s,
                max_fluid_number_density: (1.0 + parameters.max_fluid_compression) * n0,
                fluid_radius: builder.scene.numerics.number_density_radius_factor
                    * builder.scene.numerics.particle_spacing_m,
                displacement_radius: 0.5
                    * builder
                        .scene
                        .materials
                        .sand
                        .as_ref()
                        .map_or(0.0, |s| s.diameter_m),
                spacing: builder.scene.numerics.particle_spacing_m,
                count_resting_grains: parameters.count_resting_grains,
            }));
        builder
            .checkpoint::<Redeposition>()
            .add_metric("n_redeposited_total")
            .add_metric("n_displaced_total")
            .add_metric("max_state_changes");
        builder
            .add_systems(
                Stage::NeighborBuild,
                grow_redeposited_grains.after(update_neighbor_grid),
            )
            .add_systems(Stage::BedRelease, redeposit_grains.after(release_from_bed))
            .add_systems(Stage::Measure, measure_redeposition);
    }
}

/// System: grains re-deposited so far, and the most state changes of any grain.
pub fn measure_redeposition(redeposition: Res<Redeposition>, mut metrics: ResMut<Metrics>) {
    metrics.set("n_redeposited_total", redeposition.redeposited_total as f64);
    metrics.set("n_displaced_total", redeposition.displaced_total as f64);
    metrics.set("max_state_changes", redeposition.max_state_changes() as f64);
}

/// `parameters: {"bed_fluctuation": (intensity: 0.53, correlation_time_s: 0.02,
/// mean_time_s: 0.5, seed: 0)}` ([`scour_systems::coupling::nezu1993_fluctuation`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BedFluctuationParameters {
    /// `σ = u'_rms / ū` at a bed grain's centre: by default Nezu & Nakagawa's
    /// `2.30 u*` over the log law's mean at `d/2` above its origin with `k_s = 2.5 d`.
    pub intensity: f64,
    /// Correlation time `T` of each grain's fluctuation (s).
    pub correlation_time_s: f64,
    /// Time (s) of the mean forcing that the bursts scale with: long enough for the
    /// E-MPS reaction's grain-scale noise to average out.
    pub mean_time_s: f64,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for BedFluctuationParameters {
    fn default() -> Self {
        Self {
            intensity: scour_systems::coupling::nezu1993_fluctuation::nezu_nakagawa_intensity(
                0.5 / 2.5,
            ),
            correlation_time_s: 0.02,
            mean_time_s: 0.5,
            seed: 0,
        }
    }
}

impl EffectParameters for BedFluctuationParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.intensity.is_finite() && (0.0..=2.0).contains(&self.intensity)) {
            return Err((
                "intensity",
                format!("must lie in [0, 2], got {}", self.intensity),
            ));
        }
        if !(self.correlation_time_s.is_finite() && self.correlation_time_s > 0.0) {
            return Err((
                "correlation_time_s",
                format!(
                    "must be a positive time (s), got {}",
                    self.correlation_time_s
                ),
            ));
        }
        if !(self.mean_time_s.is_finite() && self.mean_time_s > 0.0) {
            return Err((
                "mean_time_s",
                format!("must be a positive time (s), got {}", self.mean_time_s),
            ));
        }
        Ok(())
    }
}

/// `bed_fluctuation`: the flow's near-bed bursts on the `WallReaction` forcing of
/// each bed-bound grain, a random factor whose mean is one
/// ([`scour_systems::coupling::nezu1993_fluctuation`]; not in the paper).
pub struct BedFluctuationEffect;

impl Plugin for BedFluctuationEffect {
    fn effect(&self) -> &'static str {
        "bed_fluctuation"
    }
    fn summary(&self) -> &'static str {
        "near-bed turbulent fluctuation of the WallReaction bed forcing (Nezu & Nakagawa 1993 intensity, Langevin in time; not in the paper)"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["drag", "bed_as_wall"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<BedFluctuationParameters>())
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.scene.coupling.bed_forcing != scour_systems::coupling::BedForcing::WallReaction {
            return Err(
                "effect `bed_fluctuation` modulates the mean bed forcing of `coupling.bed_forcing: WallReaction`; the scene has the paper's drag, which samples the water's own velocity"
                    .into(),
            );
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: BedFluctuationParameters = builder.parameters();
        builder.world.insert_resource(BedFluctuation::new(
            parameters.intensity,
            parameters.correlation_time_s,
            parameters.mean_time_s,
            parameters.seed,
        ));
        builder.checkpoint::<BedFluctuation>();
    }
}
