//! Explicit Moving Particle Simulation (E-MPS) of the water, eqs. 5–12 of the paper,
//! time-stepped as Oochi et al. (2010).
//!
//! | module | model | equations |
//! |---|---|---|
//! | [`reference`](mod@reference) | reference densities `n0`, `ng0`, `λ0` of a square lattice | 6, 11, 12 |
//! | [`number_density`] | particle number density with the solid scaling | 5, 6, 8 |
//! | [`oochi2010_pressure`] | weakly compressible pressure and its gradient | 9, 10, 11 |
//! | [`khayyer_gotoh2011_gradient`] | corrected pressure gradient (optional effect) | 11 with the corrective matrix |
//! | [`laplacian_viscosity`] | Laplacian model of the viscous term | 12 |
//! | [`eddy_viscosity`] | turbulence closures (mixing length, Smagorinsky) in the viscous term (optional effect) | 12 with `ν + ν_t` |
//! | [`oochi2010_time_step`] | predictor–corrector of the E-MPS step | 2 |
//! | [`xu2009_shifting`] | particle shifting of Xu, Stansby & Laurence (2009) (optional effect) | after 2 |

pub mod eddy_viscosity;
pub mod khayyer_gotoh2011_gradient;
pub mod laplacian_viscosity;
pub mod number_density;
pub mod oochi2010_pressure;
pub mod oochi2010_time_step;
pub mod reference;
pub mod xu2009_shifting;

use bevy_ecs::prelude::*;

use crate::kernels::{GradientWeight, NumberDensityWeight};
use crate::real::{Matrix, Real, Vector};
pub use reference::ReferenceDensities;

/// Number of space dimensions, `d` in eqs. 11–12 (vertical 2D).
pub const DIMENSIONS: Real = 2.0;

/// Everything the E-MPS models need, resolved from the scene at start-up.
#[derive(Resource, Clone, Debug)]
pub struct EmpsParameters {
    /// Rest density of water `ρ0` (kg/m³).
    pub rest_density: Real,
    /// Kinematic viscosity `ν` (m²/s).
    pub kinematic_viscosity: Real,
    /// Numerical sound speed `c` (m/s).
    pub sound_speed: Real,
    /// Weight of the number density (eq. 5) at its effective radius.
    pub density_weight: NumberDensityWeight,
    /// Weight of the pressure gradient (eq. 10).
    pub gradient_weight: GradientWeight,
    /// Weight of the Laplacian (eq. 5 at the Laplacian radius).
    pub laplacian_weight: NumberDensityWeight,
    /// Reference values of the lattice at the radii above.
    pub reference: ReferenceDensities,
}

/// The corrected pressure gradient chosen by the scene
/// ([`khayyer_gotoh2011_gradient`]): its criterion and the per-particle matrices of the
/// current step (scratch, recomputed at every `r*`).
#[derive(Resource, Clone, Debug)]
pub struct CorrectedGradient {
    /// The full corrective matrix or its isotropic part.
    pub form: khayyer_gotoh2011_gradient::CorrectionForm,
    /// Smallest eigenvalue of the corrective matrix `A_i` for which the correction
    /// applies (1).
    pub min_eigenvalue: Real,
    /// `L_i` of every particle, in sorted order.
    pub matrices: Vec<Matrix>,
}

/// The particle shifting chosen by the scene ([`xu2009_shifting`]) and its scratch.
#[derive(Resource, Clone, Debug)]
pub struct ParticleShifting {
    /// Its constants.
    pub shifting: xu2009_shifting::Shifting,
    /// Whether velocities are carried by the Taylor step.
    pub carry_velocity: bool,
    /// The shifts of the step (m), in sorted order.
    pub shift: Vec<Vector>,
    /// The carried velocities (m/s).
    pub velocity: Vec<Vector>,
    /// The largest shift of the last step (m), for the metrics.
    pub largest: Real,
}

use crate::clock::StepClock;
use crate::neighbors::{NeighborGrid, refresh_neighbor_grid};
use crate::particles::{FluidRole, ParticleBuffers};

/// System, step 1 of the E-MPS step (viscous part): adds `ν ∇²u` (eq. 12) to the
/// explicit acceleration.
pub fn apply_viscosity(
    mut particles: ResMut<ParticleBuffers>,
    neighbors: Res<NeighborGrid>,
    emps: Res<EmpsParameters>,
    turbulence: Option<ResMut<eddy_viscosity::Turbulence>>,
) {
    let p = &mut *particles;
    // With a turbulence closure (effect `turbulence`): `ν + ν_t`.
    if let Some(mut turbulence) = turbulence {
        turbulence.add_viscous_acceleration(
            &neighbors.grid,
            &p.position,
            &p.velocity,
            &p.role,
            &p.phase,
            &emps,
            &mut p.acceleration,
        );
        return;
    }
    laplacian_viscosity::add_viscous_acceleration(
        &neighbors.grid,
        &p.position,
        &p.velocity,
        &p.role,
        emps.laplacian_weight,
        emps.reference.n0_laplacian,
        emps.reference.lambda0,
        emps.kinematic_viscosity,
        &mut p.acceleration,
    );
}

/// System, step 1 of the E-MPS step: predicts `u*` and `r*` of the fluid from the
/// explicit acceleration.
pub fn predict_fluid(mut particles: ResMut<ParticleBuffers>, clock: Res<StepClock>) {
    let p = &mut *particles;
    oochi2010_time_step::predict(
        &p.role,
        &p.acceleration,
        clock.dt_s,
        &mut p.velocity,
        &mut p.position,
    );
}

/// System, steps 2–3 of the E-MPS step: number density (eq. 8) and pressure (eq. 9)
/// at `r*`, then the pressure-gradient correction (eq. 11, or its corrected form where
/// the scene asks for it).
pub fn solve_pressure(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    emps: Res<EmpsParameters>,
    clock: Res<StepClock>,
    corrected: Option<ResMut<CorrectedGradient>>,
) {
    let p = &mut *particles;
    // The predictor moved the fluid: keep the grid exact for the r* evaluation.
    refresh_neighbor_grid(p, &mut neighbors);
    let grid = &neighbors.grid;
    // Scratch that checkpoints do not hold: sized here, after a resume too.
    let n = p.len();
    p.wet_wall.resize_with(n, Default::default);
    let dry = number_density::DryWalls {
        gradient_radius: emps.gradient_weight.re,
        flags: &p.wet_wall,
    };
    p.nearest_neighbor = number_density::number_density(
        grid,
        &p.position,
        &p.role,
        &p.phase,
        p.bed_density_scale,
        &p.wall_presence,
        emps.density_weight,
        Some(dry),
        &mut p.number_density,
    );
    oochi2010_pressure::pressure(
        &p.role,
        &p.number_density,
        emps.reference.n0,
        emps.sound_speed,
        emps.rest_density,
        &mut p.pressure,
    );
    match corrected {
        None => pressure_gradient(
            p,
            grid,
            &emps,
            &oochi2010_pressure::ReferenceNormalisation::new(emps.reference.ng0, emps.rest_density),
        ),
        Some(mut corrected) => {
            let corrected = &mut *corrected;
            corrected.matrices.resize(p.len(), Matrix::IDENTITY);
            khayyer_gotoh2011_gradient::corrective_matrices(
                grid,
                &p.position,
                &p.role,
                &p.wall_presence,
                emps.gradient_weight,
                emps.reference.ng0,
                corrected.form,
                corrected.min_eigenvalue,
                &mut corrected.matrices,
            );
            let normalisation = khayyer_gotoh2011_gradient::CorrectiveNormalisation {
                matrices: &corrected.matrices,
                rest_density: emps.rest_density,
            };
            pressure_gradient(p, grid, &emps, &normalisation);
        }
    }
    oochi2010_time_step::correct(
        &p.acceleration,
        clock.dt_s,
        &mut p.velocity,
        &mut p.position,
    );
}

/// System, after the corrector: shifts the water particles
/// ([`xu2009_shifting`]) with `α = U_max Δt`, carrying their velocities along.
pub fn shift_particles(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    emps: Res<EmpsParameters>,
    clock: Res<StepClock>,
    mut shifting: ResMut<ParticleShifting>,
) {
    let p = &mut *particles;
    // The corrector moved the fluid: keep the grid exact for the shifts.
    refresh_neighbor_grid(p, &mut neighbors);
    let grid = &neighbors.grid;
    let s = &mut *shifting;
    s.shift.resize(p.len(), Vector::ZERO);
    let alpha = xu2009_shifting::largest_fluid_speed(&p.role, &p.velocity) * clock.dt_s;
    xu2009_shifting::shifts(
        grid,
        &p.position,
        &p.role,
        &p.number_density,
        emps.reference.n0,
        s.shifting,
        alpha,
        &mut s.shift,
    );
    s.largest = crate::parallel::arg_max(s.shift.len(), |i| s.shift[i].length_squared())
        .map_or(0.0, |(_, squared)| squared.sqrt());
    if s.carry_velocity {
        xu2009_shifting::apply(
            grid,
            &s.shift,
            emps.gradient_weight,
            &p.role,
            &mut p.position,
            &mut p.velocity,
            &mut s.velocity,
        );
    } else {
        xu2009_shifting::move_positions(&s.shift, &mut p.position);
    }
}

/// Eq. 11 under `normalisation` into the pressure acceleration of every particle, in
/// the buffer of the explicit acceleration, which the predictor has consumed.
fn pressure_gradient<N: oochi2010_pressure::GradientNormalisation>(
    p: &mut ParticleBuffers,
    grid: &crate::neighbors::CellGrid,
    emps: &EmpsParameters,
    normalisation: &N,
) {
    oochi2010_pressure::pressure_acceleration(
        grid,
        &p.position,
        &p.role,
        &p.wall_presence,
        &p.pressure,
        emps.gradient_weight,
        normalisation,
        &mut p.acceleration,
    );
}

/// Elastic energy of the weakly compressible water (J per metre of width):
/// `Σ_fluid V0 P_i² / (2 ρ0 c²)`, with `V0 = l0²` and `P_i` from eqs. 8–9 at the
/// current positions: the energy that compression stores, which a disordered start
/// releases as motion.
pub fn elastic_energy(
    particles: &mut ParticleBuffers,
    neighbors: &mut NeighborGrid,
    emps: &EmpsParameters,
    particle_volume: Real,
) -> Real {
    refresh_neighbor_grid(particles, neighbors);
    let p = &*particles;
    let mut density = vec![0.0; p.len()];
    number_density::number_density(
        &neighbors.grid,
        &p.position,
        &p.role,
        &p.phase,
        p.bed_density_scale,
        &p.wall_presence,
        emps.density_weight,
        None,
        &mut density,
    );
    let stiffness = 2.0 * emps.rest_density * emps.sound_speed * emps.sound_speed;
    crate::parallel::deterministic_sum(p.len(), |i| {
        if p.role[i] != FluidRole::Fluid {
            return 0.0;
        }
        let pressure = oochi2010_pressure::equation_of_state(
            density[i],
            emps.reference.n0,
            emps.sound_speed,
            emps.rest_density,
        );
        particle_volume * pressure * pressure / stiffness
    })
}
