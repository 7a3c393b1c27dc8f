//! Fluid forces on the sand, eqs. 16–21 of the paper. The coupling is one-way for
//! momentum (fluid → sand); the sand acts on the water only as a wall while it is
//! bed-bound (eq. 8, in [`crate::particles::fluid_role`]).
//!
//! | module | model | equations |
//! |---|---|---|
//! | [`local_fluid_velocity`] | fluid velocity at a grain, near-bed correction | 19, 20 (corrected), 21 |
//! | [`schiller_naumann_drag`] | drag with the Schiller–Naumann coefficient | 16, 17 |
//! | [`lift`] | lift, perpendicular to the relative velocity, away from the bed | 18 |
//! | [`bed_release`] | a grain leaves the bed (criterion of physics.md) | — |
//! | [`redeposition`] | a released grain at rest on the bed re-joins it (plug-in) | — |
//!
//! Buoyancy is the paper's: the grain density is its specific gravity in water,
//! `ρ_s = R ρ_w`, so that `m g` is already the submerged weight (`F_P` of eq. 3).

pub mod bed_release;
pub mod lift;
pub mod local_fluid_velocity;
pub mod redeposition;
pub mod schiller_naumann_drag;

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::dem::{DemState, NO_SLOT};
use crate::kernels::{NumberDensityWeight, SmoothWeight};
use crate::neighbors::{NeighborGrid, refresh_neighbor_grid};
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};
use local_fluid_velocity::{LocalFluid, near_bed_velocity, sample_local_fluid};

/// Which fluid forces act, and their constants.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct CouplingParameters {
    /// Effect `drag` (eqs. 16–17).
    pub drag: bool,
    /// Effect `lift` (eq. 18).
    pub lift: bool,
    /// Near-bed correction of eq. 21.
    pub near_bed_correction: bool,
    /// Lift coefficient `C_L` (0.2 in the paper).
    pub lift_coefficient: Real,
    /// Water density `ρ_f` (kg/m³).
    pub fluid_density: Real,
    /// Kinematic viscosity `ν` (m²/s).
    pub kinematic_viscosity: Real,
    /// Weight of the fluid-velocity average (eq. 20).
    pub velocity_weight: SmoothWeight,
    /// Weight of the fluid number density around a grain (eq. 5).
    pub density_weight: NumberDensityWeight,
    /// `ns0`: number density of the packed bed (eq. 8) at the same radius.
    pub packed_number_density: Real,
}

/// Per-grain samples of the fluid, refreshed every step (for outputs and plug-ins).
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct LocalFluidSamples(pub Vec<LocalFluid>);

/// Drag plus lift (N) on a grain of projected area `area` (m²) and diameter (m), for
/// the fluid velocity `u_f` (m/s, eq. 21 applied) and the grain velocity `u_s` (m/s).
pub fn fluid_force(
    parameters: &CouplingParameters,
    area: Real,
    diameter: Real,
    fluid_velocity: Vector,
    grain_velocity: Vector,
    away_from_bed: Option<Vector>,
) -> Vector {
    let relative = fluid_velocity - grain_velocity;
    let mut force = Vector::ZERO;
    if parameters.drag {
        force += schiller_naumann_drag::drag_force(
            parameters.fluid_density,
            area,
            diameter,
            parameters.kinematic_viscosity,
            relative,
        );
    }
    if parameters.lift {
        force += lift::lift_force(
            parameters.fluid_density,
            area,
            parameters.lift_coefficient,
            relative,
            away_from_bed,
        );
    }
    force
}

/// System, fluid-force transfer stage: samples the fluid at every grain (eqs. 19–21)
/// and sets each grain's external force to drag plus lift, held over the next DEM
/// sub-steps.
pub fn transfer_fluid_forces(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut dem: ResMut<DemState>,
    parameters: Res<CouplingParameters>,
    mut samples: ResMut<LocalFluidSamples>,
) {
    refresh_neighbor_grid(&mut particles, &mut neighbors);
    dem.follow_grid(&particles, &neighbors);
    let dem = &mut *dem;
    samples.0.resize(dem.grains(), LocalFluid::default());
    sample_local_fluid(
        &neighbors.grid,
        &particles,
        &dem.slot_of_grain,
        parameters.velocity_weight,
        parameters.density_weight,
        &mut samples.0,
    );
    let area = dem.properties.projected_area();
    let diameter = dem.properties.diameter;
    let p = &*particles;
    dem.external_force
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .zip(samples.0.par_iter())
        .zip(dem.slot_of_grain.par_iter())
        .for_each(|((force, sample), &slot)| {
            *force = Vector::ZERO;
            if slot == NO_SLOT || sample.velocity_weight_sum <= 0.0 {
                return;
            }
            let fluid_velocity = if parameters.near_bed_correction {
                near_bed_velocity(sample, parameters.packed_number_density)
            } else {
                sample.velocity
            };
            *force = fluid_force(
                &parameters,
                area,
                diameter,
                fluid_velocity,
                p.velocity[slot as usize],
                sample.away_from_bed,
            );
        });
}
