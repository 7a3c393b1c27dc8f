//! Effects of the water model: `gravity`, `viscosity` (eq. 12), `emps_pressure`
//! (eqs. 8–11) and its variant `corrected_pressure_gradient`, and the turbulence
//! closure `turbulence` and the `particle_shifting` of the arrangement.

use bevy_ecs::prelude::*;

use super::{requires_fluid, requires_moving_particles};
use crate::metrics::Metrics;
use crate::plugin::{EffectParameters, ParameterSection, Plugin, SceneContext, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use scour_systems::clock::Discretisation;
use scour_systems::emps::eddy_viscosity::{self, Closure, Columns, Turbulence};
use scour_systems::emps::khayyer_gotoh2011_gradient::CorrectionForm;
use scour_systems::emps::xu2009_shifting::Shifting;
use scour_systems::emps::{self, CorrectedGradient, EmpsParameters, ParticleShifting};
use scour_systems::gravity::{Gravity, apply_gravity};
use scour_systems::neighbors::NeighborGrid;
use scour_systems::particles::ParticleBuffers;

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
        builder.add_metric("elastic_energy_j");
        builder
            .add_systems(Stage::Pressure, emps::solve_pressure)
            .add_systems(Stage::Measure, measure_elastic_energy);
    }
}

/// `parameters: {"corrected_pressure_gradient": (form: "isotropic", min_eigenvalue: 0.8)}`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CorrectedGradientParameters {
    /// `"isotropic"` (the default: the still tank settles to `ρ g h`) or `"matrix"`
    /// (the full corrective matrix, first-order consistent). A string, because the
    /// scene's parameter sections pass through `ron::Value`, which drops enum names.
    pub form: String,
    /// Smallest eigenvalue of a particle's corrective matrix `A_i` (1 on the full
    /// lattice, about 0.5 at the free surface) for which the correction applies; below
    /// it the particle keeps eq. 11.
    pub min_eigenvalue: f64,
}

impl Default for CorrectedGradientParameters {
    fn default() -> Self {
        Self {
            form: "isotropic".into(),
            min_eigenvalue: 0.8,
        }
    }
}

impl CorrectedGradientParameters {
    /// The form named by `form`.
    pub fn correction_form(&self) -> Result<CorrectionForm, String> {
        match self.form.as_str() {
            "isotropic" => Ok(CorrectionForm::Isotropic),
            "matrix" => Ok(CorrectionForm::Matrix),
            other => Err(format!(
                "unknown form `{other}`: expected \"isotropic\" or \"matrix\""
            )),
        }
    }
}

impl EffectParameters for CorrectedGradientParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        self.correction_form().map_err(|m| ("form", m))?;
        if self.min_eigenvalue > 0.0 && self.min_eigenvalue <= 1.0 {
            Ok(())
        } else {
            Err((
                "min_eigenvalue",
                "must lie in (0, 1]: 1 is the full lattice, 0 a singular matrix".into(),
            ))
        }
    }
}

/// `corrected_pressure_gradient`: eq. 11 with the corrective matrix of Khayyer & Gotoh
/// (2011), symmetrised pair by pair
/// ([`scour_systems::emps::khayyer_gotoh2011_gradient`]).
pub struct CorrectedPressureGradientEffect;

impl Plugin for CorrectedPressureGradientEffect {
    fn effect(&self) -> &'static str {
        "corrected_pressure_gradient"
    }
    fn summary(&self) -> &'static str {
        "eq. 11 normalised by the corrective matrix of Khayyer & Gotoh (2011): its isotropic part (default) or the full matrix (first-order consistent)"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["emps_pressure"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<CorrectedGradientParameters>())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: CorrectedGradientParameters = builder.parameters();
        // `solve_pressure` takes the corrected form wherever this resource exists.
        builder.world.insert_resource(CorrectedGradient {
            form: parameters
                .correction_form()
                .expect("validated with the scene"),
            min_eigenvalue: parameters.min_eigenvalue,
            matrices: Vec::new(),
        });
    }
}

/// System: the elastic energy of the water (J/m, [`emps::elastic_energy`]).
pub fn measure_elastic_energy(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    parameters: Res<EmpsParameters>,
    discretisation: Res<Discretisation>,
    mut metrics: ResMut<Metrics>,
) {
    let l0 = discretisation.particle_spacing;
    let energy = emps::elastic_energy(&mut particles, &mut neighbors, &parameters, l0 * l0);
    metrics.set("elastic_energy_j", energy);
}

/// `parameters: {"turbulence": (model: "mixing_length", karman: 0.41)}` or
/// `(model: "smagorinsky", smagorinsky_coefficient: 0.173)`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceParameters {
    /// `"mixing_length"` (default) or `"smagorinsky"`
    /// ([`scour_systems::emps::eddy_viscosity`]).
    #[serde(default = "default_model")]
    pub model: String,
    /// Von Kármán's κ of the mixing length (0.41).
    #[serde(default = "default_karman")]
    pub karman: f64,
    /// Smagorinsky's `C_s` (0.173, Gotoh et al. 2001).
    #[serde(default = "default_smagorinsky")]
    pub smagorinsky_coefficient: f64,
}

fn default_model() -> String {
    "mixing_length".into()
}

fn default_karman() -> f64 {
    eddy_viscosity::KARMAN
}

fn default_smagorinsky() -> f64 {
    0.173
}

impl Default for TurbulenceParameters {
    fn default() -> Self {
        Self {
            model: default_model(),
            karman: default_karman(),
            smagorinsky_coefficient: default_smagorinsky(),
        }
    }
}

impl TurbulenceParameters {
    /// The closure these parameters name (validated).
    pub fn closure(&self) -> Closure {
        if self.model == "smagorinsky" {
            Closure::Smagorinsky {
                coefficient: self.smagorinsky_coefficient,
            }
        } else {
            Closure::MixingLength {
                karman: self.karman,
            }
        }
    }
}

impl EffectParameters for TurbulenceParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        if !matches!(self.model.as_str(), "mixing_length" | "smagorinsky") {
            return Err((
                "model",
                format!(
                    "must be \"mixing_length\" or \"smagorinsky\", got {:?}",
                    self.model
                ),
            ));
        }
        if !(0.2..=0.6).contains(&self.karman) {
            return Err((
                "karman",
                format!("must lie in [0.2, 0.6], got {}", self.karman),
            ));
        }
        if !(0.0..=1.0).contains(&self.smagorinsky_coefficient) {
            return Err((
                "smagorinsky_coefficient",
                format!("must lie in [0, 1], got {}", self.smagorinsky_coefficient),
            ));
        }
        Ok(())
    }
}

/// `turbulence`: an eddy viscosity `ν_t` in eq. 12 (mixing length or Smagorinsky,
/// [`scour_systems::emps::eddy_viscosity`]).
pub struct TurbulenceEffect;

impl Plugin for TurbulenceEffect {
    fn effect(&self) -> &'static str {
        "turbulence"
    }
    fn summary(&self) -> &'static str {
        "eddy viscosity in eq. 12: Prandtl's mixing length or Smagorinsky's SPS model"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["viscosity"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<TurbulenceParameters>())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: TurbulenceParameters = builder.parameters();
        let scene = builder.scene;
        let l0 = scene.numerics.particle_spacing_m;
        let (lo, hi) = (scene.domain.min_m.0, scene.domain.max_m.0);
        let columns = ((hi - lo) / l0).ceil().max(1.0) as usize;
        builder.world.insert_resource(Turbulence {
            closure: parameters.closure(),
            spacing: l0,
            grain_diameter: scene.materials.sand.as_ref().map_or(l0, |s| s.diameter_m),
            columns: Columns {
                x_min: lo,
                width: l0,
                periodic: crate::periodic::period_of(scene).is_some(),
                bed: vec![0.0; columns],
                surface: vec![0.0; columns],
            },
            gradient: Vec::new(),
            eddy: Vec::new(),
        });
        builder.add_metric("max_eddy_viscosity_m2_s");
        builder.add_systems(Stage::Measure, measure_eddy_viscosity);
    }
}

/// System: the largest eddy viscosity of the last viscous pass.
pub fn measure_eddy_viscosity(turbulence: Res<Turbulence>, mut metrics: ResMut<Metrics>) {
    let largest = turbulence.eddy.iter().copied().fold(0.0, f64::max);
    metrics.set("max_eddy_viscosity_m2_s", largest);
}

/// `parameters: {"particle_shifting": (coefficient: 0.04, surface_threshold: 0.97,
/// max_fraction: 0.1)}` ([`scour_systems::emps::xu2009_shifting`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShiftingParameters {
    /// `C` of `δr = C α R` (Xu et al. 2009 took 0.01–0.1).
    pub coefficient: f64,
    /// `β`: water whose number density is below `β n0` is free surface and stays put.
    pub surface_threshold: f64,
    /// Largest shift of a step, in particle spacings.
    pub max_fraction: f64,
    /// Whether the velocity is carried to the new place by a Taylor step (Xu et al.);
    /// without it every particle keeps its velocity, and the momentum its value.
    pub carry_velocity: bool,
}

impl Default for ShiftingParameters {
    fn default() -> Self {
        Self {
            coefficient: 0.04,
            surface_threshold: 0.97,
            max_fraction: 0.1,
            carry_velocity: true,
        }
    }
}

impl EffectParameters for ShiftingParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.coefficient > 0.0 && self.coefficient <= 1.0) {
            return Err((
                "coefficient",
                format!("must lie in (0, 1], got {}", self.coefficient),
            ));
        }
        if !(self.surface_threshold > 0.0 && self.surface_threshold <= 1.0) {
            return Err((
                "surface_threshold",
                format!("must lie in (0, 1], got {}", self.surface_threshold),
            ));
        }
        if !(self.max_fraction > 0.0 && self.max_fraction <= 0.5) {
            return Err((
                "max_fraction",
                format!("must lie in (0, 0.5], got {}", self.max_fraction),
            ));
        }
        Ok(())
    }
}

/// `particle_shifting`: after the corrector, each interior water particle moves away
/// from its closest neighbours (Xu, Stansby & Laurence 2009), its velocity carried
/// along ([`scour_systems::emps::xu2009_shifting`]).
pub struct ParticleShiftingEffect;

impl Plugin for ParticleShiftingEffect {
    fn effect(&self) -> &'static str {
        "particle_shifting"
    }
    fn summary(&self) -> &'static str {
        "particle shifting of Xu, Stansby & Laurence (2009) after the corrector, velocities carried by a Taylor step"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["emps_pressure"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<ShiftingParameters>())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let parameters: ShiftingParameters = builder.parameters();
        let l0 = builder.scene.numerics.particle_spacing_m;
        let radius = builder
            .world
            .resource::<EmpsParameters>()
            .gradient_weight
            .re;
        builder.world.insert_resource(ParticleShifting {
            shifting: Shifting {
                coefficient: parameters.coefficient,
                radius,
                surface_threshold: parameters.surface_threshold,
                max_fraction: parameters.max_fraction,
                spacing: l0,
            },
            carry_velocity: parameters.carry_velocity,
            shift: Vec::new(),
            velocity: Vec::new(),
            largest: 0.0,
        });
        builder.add_metric("max_shift_m");
        builder
            .add_systems(
                Stage::Pressure,
                emps::shift_particles.after(emps::solve_pressure),
            )
            .add_systems(Stage::Measure, measure_shift);
    }
}

/// System: the largest shift of the last step (m).
pub fn measure_shift(shifting: Res<ParticleShifting>, mut metrics: ResMut<Metrics>) {
    metrics.set("max_shift_m", shifting.largest);
}
