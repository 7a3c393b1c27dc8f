//! Fluid forces on the sand, eqs. 16–21 of the paper. As the paper writes it the
//! coupling is one-way for momentum (fluid → sand): the sand acts on the water only
//! as a wall while it is bed-bound (eq. 8, in [`crate::particles::fluid_role`]);
//! [`fluid_force_reaction`] gives the water the reaction of the force on the
//! released grains.
//!
//! | module | model | equations |
//! |---|---|---|
//! | [`local_fluid_velocity`] | fluid velocity at a grain, near-bed correction | 19, 20 (corrected), 21 |
//! | [`schiller_naumann_drag`] | drag with the Schiller–Naumann coefficient | 16, 17 |
//! | [`lift`] | lift, perpendicular to the relative velocity, away from the bed | 18 |
//! | [`bed_release`] | a grain leaves the bed (criterion of physics.md) | — |
//! | [`redeposition`] | a released grain at rest on the bed re-joins it (plug-in) | — |
//! | [`wall_reaction`] | the bed forcing consistent with the bed shear: a bed-bound grain takes the reaction of its wall forces on the water | 11, 12 (reaction) |
//! | [`fluid_force_reaction`] | the water takes the reaction of the fluid force on the released grains (Newton's third law) | 16–20 (reaction) |
//! | [`nezu1993_fluctuation`] | the near-bed turbulent fluctuation of the bed forcing (Nezu & Nakagawa 1993 intensity, Langevin in time) | — |
//!
//! Buoyancy is the paper's: the grain density is its specific gravity in water,
//! `ρ_s = R ρ_w`, so that `m g` is already the submerged weight (`F_P` of eq. 3).

pub mod bed_release;
pub mod fluid_force_reaction;
pub mod lift;
pub mod local_fluid_velocity;
pub mod nezu1993_fluctuation;
pub mod redeposition;
pub mod schiller_naumann_drag;
pub mod wall_reaction;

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
    /// The drag on bed-bound grains.
    pub bed_forcing: BedForcing,
}

/// The bed-tangential wall reaction of every grain ([`BedForcing::WallReaction`]),
/// filtered in time: the per-step reaction of a weakly compressible scheme carries
/// the pressure's noise (in the periodic channel's steady flow at S = 0.03, a
/// standard deviation 14 times its mean per exposed grain, 15 times the submerged
/// weight of a grain of R = 0.25), which would kick grains out of the bed that the
/// mean shear leaves in it.
/// `F̄ ← F̄ + (F − F̄) min(1, Δt/T)`, `T` = `filter_s`; zero off the bed, so a grain
/// that re-joins it takes the load over `T`. By grain index, checkpointed.
///
/// "Tangential" is along the bed surface: its columns (the top of the highest
/// bed-bound grain in each, [`crate::emps::eddy_viscosity::Columns`]) give its slope, by central
/// differences two columns either way, at every grain; the normal part of the
/// reaction, the overlying water's pressure, is left out.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct BedReaction {
    /// Time constant `T` of the filter (s).
    pub filter_s: Real,
    /// Filtered bed-tangential reaction of each grain (N, per grain: times `d`).
    pub filtered: Vec<Vector>,
    /// Columns of the bed surface (refreshed every step; saved for their extent).
    pub columns: crate::emps::eddy_viscosity::Columns,
    /// Scratch of the step with a turbulence closure: the eddy viscosity (m²/s) of
    /// each water particle within the Laplacian radius of a bed-bound grain, once
    /// per particle rather than once per grain beside it.
    #[serde(skip)]
    pub eddy: wall_reaction::NearWallEddy,
    /// Radius (m) of the conservative smoothing of the reaction among the bed-bound
    /// grains ([`wall_reaction::smooth_conservatively`]); 0: none.
    #[serde(default)]
    pub smoothing_radius: Real,
    /// Whether the smoothing shares the reaction in proportion to each grain's
    /// exposure, the number density of the water around it (eq. 5 at the
    /// number-density radius), rather than evenly among the bed-bound grains.
    #[serde(default)]
    pub exposure_weighted: bool,
    /// Scratch of the smoothing: each slot's reaction along the bed (N), the
    /// smoothing's sums, the smoothed reaction, and the exposures.
    #[serde(skip)]
    pub smoothing: (Vec<Vector>, Vec<Real>, Vec<Vector>, Vec<Real>),
}

/// The unit normal of the bed surface (towards the water) of `columns` above
/// abscissa `x`: vertical where the columns do not tell.
pub fn bed_normal(columns: &crate::emps::eddy_viscosity::Columns, x: Real) -> Vector {
    if columns.bed.len() < 5 {
        return Vector::Y;
    }
    let k = ((x - columns.x_min) / columns.width).floor() as i64;
    let at = |k: i64| columns.bed[columns.at(k)];
    let (before, after) = (at(k - 2), at(k + 2));
    if !(before.is_finite() && after.is_finite()) {
        return Vector::Y;
    }
    let slope = (after - before) / (4.0 * columns.width);
    Vector::new(-slope, 1.0).normalize()
}

/// The drag on a bed-bound grain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BedForcing {
    /// The paper's drag (eqs. 16–21) on every grain (the default).
    #[default]
    Paper,
    /// On bed-bound grains, the bed-tangential part of the reaction of their wall
    /// forces on the water ([`wall_reaction`]), times the slab width `d`, with the
    /// paper's lift; grains off the bed keep the paper's drag. Consistent with the
    /// bed shear, and noisy at the grain scale: not the default (docs/validation.md).
    WallReaction,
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
#[allow(
    clippy::too_many_arguments,
    reason = "a system names each resource it reads"
)]
pub fn transfer_fluid_forces(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut dem: ResMut<DemState>,
    parameters: Res<CouplingParameters>,
    mut samples: ResMut<LocalFluidSamples>,
    emps: Option<Res<crate::emps::EmpsParameters>>,
    turbulence: Option<Res<crate::emps::eddy_viscosity::Turbulence>>,
    discretisation: Option<Res<crate::clock::Discretisation>>,
    reaction_state: Option<ResMut<BedReaction>>,
    fluctuation: Option<ResMut<nezu1993_fluctuation::BedFluctuation>>,
    clock: Res<crate::clock::StepClock>,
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
    // The reaction needs the water model's constants; without them (no pressure
    // stage) the paper's drag applies.
    let reaction = match (parameters.bed_forcing, &emps, &discretisation) {
        (BedForcing::WallReaction, Some(emps), Some(discretisation)) if parameters.drag => {
            Some((&**emps, discretisation.particle_spacing))
        }
        _ => None,
    };
    let turbulence = turbulence.as_deref();
    let grid = &neighbors.grid;
    let mut reaction_state = reaction_state;
    let mut no_state = BedReaction::default();
    let active = reaction.is_some() && reaction_state.is_some();
    let state = reaction_state.as_deref_mut().unwrap_or(&mut no_state);
    let relax = if state.filter_s > 0.0 {
        (clock.dt_s / state.filter_s).min(1.0)
    } else {
        1.0
    };
    // Allocates only for a transfer without the state (a plug-in's own schedule).
    state.filtered.resize(dem.grains(), Vector::ZERO);
    let bed_bound = |i: usize| {
        p.phase[i] == crate::components::Phase::Solid
            && p.role[i] == crate::particles::FluidRole::Wall
    };
    if active {
        // The bed's own surface: the tops of the bed-bound grains (a wall beside the
        // bed, a tank's side, would be a cliff).
        state.columns.measure(&p.position, &p.role, bed_bound, |i| {
            p.position[i].y + 0.5 * diameter
        });
    }
    let BedReaction {
        filtered,
        columns,
        eddy,
        smoothing_radius,
        exposure_weighted,
        smoothing: (raw, sums, smoothed, exposure),
        ..
    } = state;
    let columns = &*columns;
    let eddy = match (reaction, turbulence) {
        (Some((emps, _)), Some(turbulence)) if active => {
            eddy.compute(grid, p, emps, turbulence, bed_bound);
            Some(&eddy.viscosity[..])
        }
        _ => None,
    };
    // The bed-tangential reaction of a bed-bound grain (N, per grain: times `d`).
    let along_bed = |slot: usize, emps: &crate::emps::EmpsParameters, spacing: Real| {
        let push = wall_reaction::wall_reaction(grid, p, emps, eddy, spacing, slot);
        let normal = bed_normal(columns, p.position[slot].x);
        wall_reaction::tangential_part(push, normal) * diameter
    };
    let smoothed = match reaction {
        Some((emps, spacing)) if active && *smoothing_radius > 0.0 => {
            raw.resize(p.len(), Vector::ZERO);
            raw.par_iter_mut()
                .with_min_len(MIN_PARTICLES_PER_TASK)
                .enumerate()
                .for_each(|(i, f)| {
                    *f = if bed_bound(i) {
                        along_bed(i, emps, spacing)
                    } else {
                        Vector::ZERO
                    };
                });
            smoothed.resize(p.len(), Vector::ZERO);
            let exposure = if *exposure_weighted {
                let density = parameters.density_weight;
                let water = |i: usize| p.role[i] == crate::particles::FluidRole::Fluid;
                exposure.resize(p.len(), 0.0);
                exposure
                    .par_iter_mut()
                    .with_min_len(MIN_PARTICLES_PER_TASK)
                    .enumerate()
                    .for_each(|(g, e)| {
                        *e = 0.0;
                        if bed_bound(g) {
                            grid.for_each_neighbor_among(
                                &p.position,
                                g,
                                density.re,
                                water,
                                |_, _, r| {
                                    *e += crate::kernels::Weight::weight(&density, r);
                                },
                            );
                        }
                    });
                Some(&exposure[..])
            } else {
                None
            };
            wall_reaction::smooth_conservatively(
                grid,
                &p.position,
                bed_bound,
                *smoothing_radius,
                raw,
                exposure,
                sums,
                smoothed,
            );
            Some(&smoothed[..])
        }
        _ => None,
    };
    dem.external_force
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .zip(samples.0.par_iter())
        .zip(dem.slot_of_grain.par_iter())
        .zip(filtered.par_iter_mut())
        .for_each(|(((force, sample), &slot), mean)| {
            *force = Vector::ZERO;
            let bound =
                slot != NO_SLOT && p.role[slot as usize] == crate::particles::FluidRole::Wall;
            if !bound {
                *mean = Vector::ZERO;
            }
            if slot == NO_SLOT || sample.velocity_weight_sum <= 0.0 {
                return;
            }
            let fluid_velocity = if parameters.near_bed_correction {
                near_bed_velocity(sample, parameters.packed_number_density)
            } else {
                sample.velocity
            };
            let slot = slot as usize;
            if let Some((emps, spacing)) = reaction
                && p.role[slot] == crate::particles::FluidRole::Wall
            {
                // A bed-bound grain: the reaction along the bed, the lift across.
                let target = smoothed.map_or_else(|| along_bed(slot, emps, spacing), |f| f[slot]);
                *mean += (target - *mean) * relax;
                let lift_only = CouplingParameters {
                    drag: false,
                    ..*parameters
                };
                *force = *mean
                    + fluid_force(
                        &lift_only,
                        area,
                        diameter,
                        fluid_velocity,
                        p.velocity[slot],
                        sample.away_from_bed,
                    );
                return;
            }
            *force = fluid_force(
                &parameters,
                area,
                diameter,
                fluid_velocity,
                p.velocity[slot],
                sample.away_from_bed,
            );
        });
    // The flow's bursts on the bed-bound grains' forcing (nezu1993_fluctuation).
    if let Some(mut fluctuation) = fluctuation
        && reaction.is_some()
        && active
    {
        fluctuation.advance(dem.grains(), clock.step, clock.dt_s);
        let slot_of_grain = &dem.slot_of_grain;
        fluctuation.add_bursts(
            &mut dem.external_force,
            filtered,
            |grain| {
                let slot = slot_of_grain[grain];
                slot != NO_SLOT && p.role[slot as usize] == crate::particles::FluidRole::Wall
            },
            clock.dt_s,
        );
    }
}
