//! Effects of the water model: `gravity`, `viscosity` (eq. 12), `emps_pressure`
//! (eqs. 8–11) and its variant `corrected_pressure_gradient`.

use bevy_ecs::prelude::*;

use super::{requires_fluid, requires_moving_particles};
use crate::metrics::Metrics;
use crate::plugin::{EffectParameters, ParameterSection, Plugin, SceneContext, SimulationBuilder};
use crate::scene::vector;
use crate::schedule::Stage;
use scour_systems::clock::Discretisation;
use scour_systems::emps::khayyer_gotoh2011_gradient::CorrectionForm;
use scour_systems::emps::{self, CorrectedGradient, EmpsParameters};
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
