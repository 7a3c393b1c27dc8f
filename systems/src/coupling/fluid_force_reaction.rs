//! The reaction of the fluid force on the released grains, given back to the water
//! (Newton's third law; the paper is silent on it, effect `fluid_force_reaction`).
//!
//! Without it the coupling is one-way for the grains off the bed: drag and lift
//! (eqs. 16–18) accelerate them, and the water that drives them loses nothing. A
//! grain on the bed is a wall for the water (eq. 8) and holds it back through the
//! wall terms of eqs. 11–12; once released it is not seen by the water at all, so
//! every release takes a share of the bed's resistance away from the flow, which
//! accelerates, releases more, and in a periodic channel runs away into sheet flow
//! (docs/validation.md). With the reaction, the momentum that a moving grain takes
//! from the flow is taken from the water around it, and the bed still receives it,
//! through the grain's contacts.
//!
//! The force `F_s` (N) on released grain `s` is shared among the water particles that
//! its fluid velocity was sampled from, with the same weights (eqs. 19–20):
//!
//! ```text
//! Δu_i = − Δt / m_w  Σ_s F_s ws(|r_i − r_s|) / Σ_j ws(|r_j − r_s|),   m_w = ρ_f l0² b
//! ```
//!
//! where `b = d` is the slab width of the 2D convention (the grain's force is that on
//! a sphere, the water particle's mass per unit width is `ρ_f l0²`). The shares of a
//! grain add up to one, so `Σ_i m_w Δu_i = −Δt Σ_s F_s` to round-off. Gather form: each
//! water particle sums over the grains around it, in the grid's fixed order, found
//! from the cells (the lists of the water leave the released grains out).
//!
//! Bed-bound grains are left out: the water already feels them as walls, and with
//! [`super::BedForcing::WallReaction`] their forcing is the reaction of those wall
//! terms.

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::components::Phase;
use crate::dem::{DemState, NO_PARTNER};
use crate::kernels::{SmoothWeight, Weight};
use crate::neighbors::{CellGrid, NeighborGrid};
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

use super::local_fluid_velocity::LocalFluid;

/// Gives the water around every released grain the reaction `−F_s` of its fluid
/// force over a step `dt` (s): `fluid_force[g]` (N) and `samples[g]` are by grain
/// index (`grain_of_id` maps a particle id to it), `water_mass` (kg) is `m_w` of the
/// module's doc.
#[allow(
    clippy::too_many_arguments,
    reason = "the reaction's inputs: the grid, the buffers, the grains' forces and samples, the weight and the constants"
)]
pub fn give_back_fluid_forces(
    grid: &CellGrid,
    particles: &mut ParticleBuffers,
    grain_of_id: &[u32],
    fluid_force: &[Vector],
    samples: &[LocalFluid],
    velocity_weight: SmoothWeight,
    water_mass: Real,
    dt: Real,
) {
    if !FluidRole::any_ignored(&particles.role) {
        return;
    }
    let scale = dt / water_mass;
    // In place: a water particle's kick depends on positions and the grains' forces,
    // never on another particle's velocity.
    let ParticleBuffers {
        id,
        phase,
        role,
        position,
        velocity,
        ..
    } = particles;
    let (id, phase, role, position) = (&*id, &*phase, &*role, &*position);
    velocity
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, u)| {
            if role[i] != FluidRole::Fluid {
                return;
            }
            let mut kick = Vector::ZERO;
            // From the cells, not the lists: a water particle's list leaves out the
            // grains that the water ignores (crate::neighbors::refresh_neighbor_grid).
            grid.for_each_near_point(position, position[i], velocity_weight.re, |s, _, r| {
                if phase[s] != Phase::Solid || role[s] != FluidRole::Ignored {
                    return;
                }
                let grain = grain_of_id[id[s] as usize];
                if grain == NO_PARTNER {
                    return;
                }
                let sample = &samples[grain as usize];
                if sample.velocity_weight_sum > 0.0 {
                    kick -= fluid_force[grain as usize] * velocity_weight.weight(r)
                        / sample.velocity_weight_sum;
                }
            });
            *u += kick * scale;
        });
}

/// System, fluid-force transfer stage (after [`super::transfer_fluid_forces`]): the
/// water around each released grain takes the reaction of the grain's fluid force.
pub fn react_on_the_water(
    mut particles: ResMut<ParticleBuffers>,
    neighbors: Res<NeighborGrid>,
    dem: Res<DemState>,
    parameters: Res<super::CouplingParameters>,
    samples: Res<super::LocalFluidSamples>,
    discretisation: Res<crate::clock::Discretisation>,
    clock: Res<crate::clock::StepClock>,
) {
    // Per grain of the slab width b = d (the module's doc).
    let water_mass = discretisation.fluid_particle_mass * dem.properties.diameter;
    give_back_fluid_forces(
        &neighbors.grid,
        &mut particles,
        &dem.grain_of_id,
        &dem.external_force,
        &samples.0,
        parameters.velocity_weight,
        water_mass,
        clock.dt_s,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coupling::local_fluid_velocity::sample_local_fluid;
    use crate::kernels::NumberDensityWeight;

    /// Water on a jittered lattice, three released grains among it (one of them with
    /// fewer water neighbours, at the band's edge) and one bed-bound grain: the water's
    /// momentum changes by `−Δt Σ F` of the released grains to round-off, only water
    /// within reach of them moves, and the bed-bound grain's force is not given back.
    #[test]
    fn the_water_takes_the_released_grains_forces_and_nothing_else() {
        let (l0, d, dt) = (0.005, 0.005, 5e-5);
        let weight = SmoothWeight { re: 2.1 * l0 };
        let mut next = crate::dem::uniform_sequence(3);
        let mut items = Vec::new();
        for i in 0..16 {
            for j in 0..8 {
                let jitter = Vector::new(next() - 0.5, next() - 0.5) * (0.2 * l0);
                let x = Vector::new(i as Real, j as Real) * l0 + jitter;
                items.push((Phase::Fluid, FluidRole::Fluid, x));
            }
        }
        let grains = [
            (FluidRole::Ignored, Vector::new(0.021, 0.013)),
            (FluidRole::Ignored, Vector::new(0.024, 0.016)),
            (FluidRole::Ignored, Vector::new(0.060, 0.036)),
            (FluidRole::Wall, Vector::new(0.045, 0.011)),
        ];
        for (role, x) in grains {
            items.push((Phase::Solid, role, x));
        }
        let mut p = ParticleBuffers::default();
        p.resize(items.len());
        let mut grid = CellGrid::new(Vector::splat(-0.03), Vector::splat(0.13), weight.re, 0.0);
        let positions: Vec<Vector> = items.iter().map(|it| it.2).collect();
        let order = grid.build(&positions).to_vec();
        let mut grain_of_id = vec![NO_PARTNER; items.len()];
        let mut slot_of_grain = vec![0; grains.len()];
        for (k, &old) in order.iter().enumerate() {
            let (phase, role, x) = items[old as usize];
            (p.id[k], p.phase[k], p.role[k], p.position[k]) = (old, phase, role, x);
            p.velocity[k] = Vector::new(0.3 + 10.0 * x.y, 0.0);
            if phase == Phase::Solid {
                let grain = old as usize - 128;
                grain_of_id[old as usize] = grain as u32;
                slot_of_grain[grain] = k as u32;
            }
        }
        let mut samples = vec![LocalFluid::default(); grains.len()];
        let density = NumberDensityWeight { re: 2.1 * l0 };
        sample_local_fluid(&grid, &p, &slot_of_grain, weight, density, &mut samples);
        let force = [
            Vector::new(2e-3, 1e-4),
            Vector::new(1.5e-3, -3e-4),
            Vector::new(-7e-4, 4e-4),
            Vector::new(5e-2, 0.0),
        ];
        let before = p.velocity.clone();
        let mass = 1000.0 * l0 * l0 * d;
        give_back_fluid_forces(
            &grid,
            &mut p,
            &grain_of_id,
            &force,
            &samples,
            weight,
            mass,
            dt,
        );
        let mut gained = Vector::ZERO;
        for (k, &was) in before.iter().enumerate() {
            let change = p.velocity[k] - was;
            if p.phase[k] == Phase::Solid {
                assert_eq!(change, Vector::ZERO, "a grain's velocity changed");
                continue;
            }
            gained += change * mass;
            let reach = grains[..3]
                .iter()
                .any(|(_, x)| (p.position[k] - *x).length() < weight.re);
            assert_eq!(
                change != Vector::ZERO,
                reach,
                "slot {k} at {}",
                p.position[k]
            );
        }
        let given = -(force[0] + force[1] + force[2]) * dt;
        assert!(
            (gained - given).length() < 1e-12 * given.length(),
            "{gained} against {given}"
        );
    }
}
