//! The engine core and the built-in effects, registered through the public plug-in
//! API like any researcher's plug-in.
//!
//! | effect | systems | stage |
//! |---|---|---|
//! | (core) | `gather_particles`, `update_neighbor_grid`, `predict_fluid`, `check_finite_state`, `scatter_particles`, `measure_state`, `measure_probes` | every stage it names |
//! | `gravity` | `apply_gravity` | body forces |
//! | `viscosity` | `apply_viscosity` (eq. 12) | viscous forces |
//! | `turbulence` (`parameters`) | (`apply_viscosity` with `ν + ν_t`: mixing length or Smagorinsky), `measure_eddy_viscosity` | viscous forces, measure |
//! | `emps_pressure` | `solve_pressure` (eqs. 8–11) | pressure |
//! | `corrected_pressure_gradient` (`parameters`) | (`solve_pressure` with the corrective matrix of Khayyer & Gotoh 2011) | pressure |
//! | `particle_shifting` (`parameters`) | `shift_particles` (Xu, Stansby & Laurence 2009), `measure_shift` | pressure (after the corrector), measure |
//! | `stability_monitor` | `check_speed_bounds` (particle Courant bound, runaway speed), `check_particle_placement` (wall penetration, clustering), `check_periodic_domain_kept` (with `periodic_x`, a particle leaving through the top or bottom) | check |
//! | `adaptive_time_step` (`parameters`) | `choose_time_step` (Courant, viscous, DEM bounds) | check |
//! | `bed_as_wall` | (bed-bound grains are walls for the water, eq. 8 scaling `n0/ns0`) | gather |
//! | `drag`, `lift`, `near_bed_correction` | `transfer_fluid_forces` (eqs. 16–21) | fluid-force transfer |
//! | `fluid_force_reaction` | `react_on_the_water` (the reaction of the drag and lift on released grains, on the water around them) | fluid-force transfer |
//! | `bed_release` | `release_from_bed`, `measure_bed` | bed release, measure |
//! | `redeposition` (plug-in, `parameters`) | `redeposit_grains`, `measure_redeposition` | bed release, measure |
//! | `bed_fluctuation` (plug-in, `parameters`) | (`transfer_fluid_forces` with the near-bed fluctuation of Nezu & Nakagawa 1993) | fluid-force transfer |
//! | `inflow` | `feed_inflow` | integrate |
//! | `outflow` | `drain_outflow` | integrate |
//! | `uniform_flow_metrics` (`parameters`) | `measure_uniform_flow`, `write_velocity_profile` | measure, record |
//! | `periodic_x` | (the neighbour grid wraps round the domain's ends; nothing leaves through them) | neighbour build |
//! | `scour_metrics` | `measure_scour`, `write_bed_profile` (see [`crate::scour_outputs`]) | measure, record |
//! | `recorder` | `record_frame`, `finish_recording` (see [`crate::recorder`]) | record, finish |
//! | `dem_contacts` | `step_sand` (eqs. 3–4, 13–15), `measure_sand` | DEM contacts, measure |
//! | `rolling_resistance` (`parameters`) | (`step_sand` with model C of Ai et al. 2011) | DEM contacts |

mod boundaries;
mod core;
mod coupling;
mod fluid;
mod sand;
mod stability;
mod uniform_flow;

pub use boundaries::{
    InflowEffect, OutflowEffect, PeriodicXEffect, TailgateEffect, TailwaterProbe, measure_inflow,
    measure_outflow, measure_tailwater,
};
pub use core::Core;
pub use coupling::{
    BedAsWallEffect, BedFluctuationEffect, BedFluctuationParameters, BedReleaseEffect, DragEffect,
    FluidForceReactionEffect, LiftEffect, NearBedCorrectionEffect, RedepositionEffect,
    RedepositionParameters, measure_bed, measure_redeposition, packed_number_density,
    single_grain_weight,
};
pub use fluid::{
    CorrectedGradientParameters, CorrectedPressureGradientEffect, EmpsPressureEffect,
    GravityEffect, ParticleShiftingEffect, ShiftingParameters, TurbulenceEffect,
    TurbulenceParameters, ViscosityEffect, measure_eddy_viscosity, measure_shift,
};
pub use sand::{
    DemContactsEffect, DemTiming, ROLLING_COEFFICIENT_FOR_REPOSE, RollingResistanceEffect,
    RollingResistanceParameters, SAND_COLUMNS, dem_timing, measure_sand, rolling_resistance,
    sand_properties,
};
pub use stability::{AdaptiveTimeStepEffect, AdaptiveTimeStepParameters, StabilityMonitorEffect};
pub use uniform_flow::{
    UniformFlow, UniformFlowMetricsEffect, UniformFlowParameters, measure_uniform_flow,
    write_velocity_profile,
};

use crate::plugin::{Registry, SceneContext};
use scour_systems::components::Phase;

impl Registry {
    /// The engine core and every built-in effect.
    pub fn with_builtin_effects() -> Self {
        let mut registry = Self::empty();
        register_builtin(&mut registry);
        registry
    }
}

/// Registers the core and every built-in effect.
pub fn register_builtin(registry: &mut Registry) {
    registry
        .register_core(Core)
        .register(GravityEffect)
        .register(ViscosityEffect)
        .register(EmpsPressureEffect)
        .register(CorrectedPressureGradientEffect)
        .register(DemContactsEffect)
        .register(RollingResistanceEffect)
        .register(crate::recorder::RecorderEffect)
        .register(StabilityMonitorEffect)
        .register(AdaptiveTimeStepEffect)
        .register(BedAsWallEffect)
        .register(DragEffect)
        .register(LiftEffect)
        .register(FluidForceReactionEffect)
        .register(NearBedCorrectionEffect)
        .register(BedReleaseEffect)
        .register(RedepositionEffect)
        .register(BedFluctuationEffect)
        .register(InflowEffect)
        .register(OutflowEffect)
        .register(crate::scour_outputs::ScourMetricsEffect)
        .register(PeriodicXEffect)
        .register(TurbulenceEffect)
        .register(ParticleShiftingEffect)
        .register(UniformFlowMetricsEffect)
        .register(TailgateEffect);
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
