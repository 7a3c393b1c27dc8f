//! Particle shifting of Xu, Stansby & Laurence (2009, *J. Comput. Phys.* 228,
//! 6703–6725): after each step every interior water particle moves a little away from
//! its closest neighbours, so that the arrangement stays near-uniform and disordered,
//! never settling into a packing that carries a shear stress elastically.
//!
//! ```text
//! δr_i = C α R_i,   R_i = Σ_j (r̄_i² / r_ij²) n_ij,   n_ij = (r_i − r_j) / r_ij,
//! r̄_i = (1/N_i) Σ_j r_ij,   α = U_max Δt
//! ```
//!
//! over the `N_i` neighbours `j` (water, walls, dummies, bed-bound grains) within
//! the radius of the shift, `U_max` the largest water speed of the step (m/s) and `C`
//! dimensionless (Xu et al. took 0.01–0.1). `δr` has the units of `α` (m), `R` none.
//!
//! The particle's velocity is carried to its new place by the first-order Taylor
//! expansion, as Xu et al. did: `u_i ← u_i + (δr_i · ∇) u_i`, with the consistent
//! gradient of [`crate::emps::eddy_viscosity::velocity_gradient_of`]; a shift thus
//! moves the particle within the flow without moving the flow.
//!
//! Free-surface particles (number density below `β n0`) do not shift: their
//! neighbourhood is one-sided, and `R_i` would push them out of the water. A shift is
//! capped at `max_fraction l0`, so that a pair that came too close cannot throw one
//! of its particles a spacing in one step.
//!
//! Gather form: every shift is computed from the positions before any is applied, each
//! particle writing its own slot; the result does not depend on the thread count.

use rayon::prelude::*;

use crate::emps::eddy_viscosity::velocity_gradient_of;
use crate::kernels::GradientWeight;
use crate::neighbors::CellGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// The constants of the shifting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shifting {
    /// `C` (dimensionless).
    pub coefficient: Real,
    /// Radius of the neighbours that push (m).
    pub radius: Real,
    /// `β`: a particle whose number density is below `β n0` is at the free surface.
    pub surface_threshold: Real,
    /// Largest shift of one step, in particle spacings.
    pub max_fraction: Real,
    /// Particle spacing `l0` (m).
    pub spacing: Real,
}

/// `R_i` of fluid particle `i` (dimensionless): `r̄² Σ_j n_ij / r_ij²`.
#[inline]
pub fn shift_direction(
    grid: &CellGrid,
    position: &[Vector],
    radius: Real,
    among: impl Fn(usize) -> bool,
    i: usize,
) -> Vector {
    let (mut push, mut distance, mut count) = (Vector::ZERO, 0.0, 0usize);
    grid.for_each_neighbor_among(position, i, radius, among, |_, offset, r| {
        // `offset` is r_j − r_i: n_ij / r² = −offset / r³.
        push -= offset / (r * r * r);
        distance += r;
        count += 1;
    });
    if count == 0 {
        return Vector::ZERO;
    }
    let mean = distance / count as Real;
    push * (mean * mean)
}

/// The shift `δr_i` (m) of every fluid particle into `shift` (zero for the others and
/// at the free surface), for `α = U_max Δt` (m).
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn shifts(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    number_density: &[Real],
    n0: Real,
    shifting: Shifting,
    alpha: Real,
    shift: &mut [Vector],
) {
    let among = |j: usize| role[j].counts_in_number_density();
    let limit = shifting.max_fraction * shifting.spacing;
    shift
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, s)| {
            *s = Vector::ZERO;
            if role[i] != FluidRole::Fluid || number_density[i] < shifting.surface_threshold * n0 {
                return;
            }
            let r = shift_direction(grid, position, shifting.radius, among, i);
            let delta = r * (shifting.coefficient * alpha);
            let length = delta.length();
            *s = if length > limit {
                delta * (limit / length)
            } else {
                delta
            };
        });
}

/// Applies `shift` to the positions and carries the velocities along by
/// `u_i ← u_i + (δr_i · ∇) u_i`, the gradients taken before any particle moves.
/// `scratch` holds the new velocities.
pub fn apply(
    grid: &CellGrid,
    shift: &[Vector],
    gradient_weight: GradientWeight,
    role: &[FluidRole],
    position: &mut [Vector],
    velocity: &mut [Vector],
    scratch: &mut Vec<Vector>,
) {
    scratch.resize(position.len(), Vector::ZERO);
    let among = |j: usize| role[j].counts_in_number_density();
    {
        let (position, velocity) = (&*position, &*velocity);
        scratch
            .par_iter_mut()
            .with_min_len(MIN_PARTICLES_PER_TASK)
            .enumerate()
            .for_each(|(i, u)| {
                let ds = shift[i];
                *u = velocity[i];
                if ds == Vector::ZERO {
                    return;
                }
                let g = velocity_gradient_of(grid, position, velocity, gradient_weight, among, i);
                *u += Vector::new(
                    g[0][0] * ds.x + g[0][1] * ds.y,
                    g[1][0] * ds.x + g[1][1] * ds.y,
                );
            });
    }
    velocity.copy_from_slice(scratch);
    move_positions(shift, position);
}

/// Applies `shift` to the positions alone.
pub fn move_positions(shift: &[Vector], position: &mut [Vector]) {
    position
        .par_iter_mut()
        .zip(shift.par_iter())
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .for_each(|(r, ds)| *r += *ds);
}

/// The largest speed among the fluid particles (m/s): `U_max` of `α`.
pub fn largest_fluid_speed(role: &[FluidRole], velocity: &[Vector]) -> Real {
    crate::parallel::arg_max(velocity.len(), |i| {
        if role[i] == FluidRole::Fluid {
            velocity[i].length_squared()
        } else {
            0.0
        }
    })
    .map_or(0.0, |(_, speed_squared)| speed_squared.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    const L0: Real = 0.01;

    fn lattice(n: usize) -> Vec<Vector> {
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                pos.push(Vector::new(i as Real, j as Real) * L0);
            }
        }
        pos
    }

    fn sorted(pos: &[Vector], radius: Real) -> (CellGrid, Vec<Vector>) {
        let mut grid = CellGrid::new(Vector::splat(-0.02), Vector::splat(0.12), radius, 0.0);
        let order = grid.build(pos).to_vec();
        let pos = order.iter().map(|&k| pos[k as usize]).collect();
        (grid, pos)
    }

    fn shifting() -> Shifting {
        Shifting {
            coefficient: 0.04,
            radius: 2.1 * L0,
            surface_threshold: 0.97,
            max_fraction: 0.1,
            spacing: L0,
        }
    }

    /// The shifts at `alpha` with every particle at `n0` (none at the free surface).
    fn interior_shifts(
        grid: &CellGrid,
        pos: &[Vector],
        role: &[FluidRole],
        alpha: Real,
    ) -> Vec<Vector> {
        let density = vec![1.0; pos.len()];
        let mut shift = vec![Vector::ZERO; pos.len()];
        shifts(
            grid,
            pos,
            role,
            &density,
            1.0,
            shifting(),
            alpha,
            &mut shift,
        );
        shift
    }

    fn at(pos: &[Vector], point: Vector) -> usize {
        pos.iter()
            .position(|x| (*x - point).length() < 1e-9)
            .unwrap()
    }

    /// On a full lattice every particle's neighbourhood is symmetric: no shift.
    #[test]
    fn a_full_lattice_does_not_shift() {
        let (grid, pos) = sorted(&lattice(9), 2.1 * L0);
        let centre = at(&pos, Vector::splat(0.04));
        let r = shift_direction(&grid, &pos, 2.1 * L0, |_| true, centre);
        assert!(r.length() < 1e-12, "{r}");
    }

    /// A particle pushed towards one neighbour shifts away from it, by `C α R` with
    /// `R` summed by hand over its 12 neighbours within 2.1 l0.
    #[test]
    fn a_particle_shifts_away_from_a_close_neighbour() {
        let mut pos = lattice(9);
        let moved = at(&pos, Vector::splat(0.04));
        pos[moved].x += 0.2 * L0;
        let (grid, pos) = sorted(&pos, 2.1 * L0);
        let i = at(&pos, Vector::new(0.042, 0.04));
        let alpha = 1e-4;
        let shift_of = |role: &[FluidRole], density: &[Real]| {
            let mut shift = vec![Vector::ZERO; pos.len()];
            shifts(
                &grid,
                &pos,
                role,
                density,
                1.0,
                shifting(),
                alpha,
                &mut shift,
            );
            shift[i]
        };
        let (role, density) = (vec![FluidRole::Fluid; pos.len()], vec![1.0; pos.len()]);
        let shift = shift_of(&role, &density);
        // By hand: every neighbour within 2.1 l0 of (4.2, 4) l0 on the lattice.
        let (mut push, mut distance, mut count) = (Vector::ZERO, 0.0, 0);
        for p in lattice(9) {
            let d = Vector::new(0.042, 0.04) - p;
            let r = d.length();
            if r > 1e-12 && r < 2.1 * L0 && p != Vector::splat(0.04) {
                push += d / (r * r * r);
                distance += r;
                count += 1;
            }
        }
        let mean = distance / count as Real;
        let expected = push * (mean * mean) * (0.04 * alpha);
        assert!((shift - expected).length() < 1e-15, "{shift} vs {expected}");
        // Away from (5, 4) l0, the neighbour it came close to.
        assert!(shift.x < 0.0 && shift.y.abs() < 1e-15, "{shift}");
        // Walls and surface particles keep their place.
        let mut wall = role.clone();
        wall[i] = FluidRole::Wall;
        assert_eq!(shift_of(&wall, &density), Vector::ZERO);
        let mut surface = density;
        surface[i] = 0.9;
        assert_eq!(shift_of(&role, &surface), Vector::ZERO);
    }

    /// A huge `α` is capped at `max_fraction l0`.
    #[test]
    fn a_shift_is_capped() {
        let mut pos = lattice(9);
        let moved = at(&pos, Vector::splat(0.04));
        pos[moved].x += 0.3 * L0;
        let (grid, pos) = sorted(&pos, 2.1 * L0);
        let i = at(&pos, Vector::new(0.043, 0.04));
        let shift = interior_shifts(&grid, &pos, &vec![FluidRole::Fluid; pos.len()], 1.0);
        assert!((shift[i].length() - 0.1 * L0).abs() < 1e-15);
    }

    /// In a linear shear flow `u = (γ y, 0)` the Taylor step gives a shifted particle
    /// the flow's velocity at its new place, exactly.
    #[test]
    fn the_velocity_is_carried_to_the_new_place() {
        let (grid, mut pos) = sorted(&lattice(9), 2.1 * L0);
        let gamma = 3.0;
        let mut vel: Vec<Vector> = pos.iter().map(|p| Vector::new(gamma * p.y, 0.0)).collect();
        let i = at(&pos, Vector::splat(0.04));
        let mut shift = vec![Vector::ZERO; pos.len()];
        shift[i] = Vector::new(1e-4, 2e-4);
        let role = vec![FluidRole::Fluid; pos.len()];
        let mut scratch = Vec::new();
        let weight = GradientWeight { re: 2.1 * L0 };
        apply(
            &grid,
            &shift,
            weight,
            &role,
            &mut pos,
            &mut vel,
            &mut scratch,
        );
        assert!((pos[i] - Vector::new(0.0401, 0.0402)).length() < 1e-15);
        assert!((vel[i].x - gamma * 0.0402).abs() < 1e-12, "{}", vel[i]);
        assert!(vel[i].y.abs() < 1e-12);
    }

    /// A disordered block relaxes: the spread of nearest-neighbour distances shrinks
    /// under repeated shifts.
    #[test]
    fn repeated_shifts_make_a_disordered_block_more_uniform() {
        let mut seed = 12345u64;
        let mut random = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as Real / (1u64 << 53) as Real) - 0.5
        };
        let mut pos: Vec<Vector> = lattice(9)
            .into_iter()
            .map(|p| p + Vector::new(random(), random()) * 0.3 * L0)
            .collect();
        let interior = |p: Vector| p.x > 0.025 && p.x < 0.055 && p.y > 0.025 && p.y < 0.055;
        let spread = |pos: &[Vector]| {
            let near: Vec<Real> = pos
                .iter()
                .filter(|p| interior(**p))
                .map(|p| {
                    pos.iter()
                        .filter(|q| *q != p)
                        .map(|q| (*q - *p).length())
                        .fold(Real::INFINITY, Real::min)
                })
                .collect();
            let mean = near.iter().sum::<Real>() / near.len() as Real;
            (near.iter().map(|r| (r - mean).powi(2)).sum::<Real>() / near.len() as Real).sqrt()
                / mean
        };
        let before = spread(&pos);
        for _ in 0..200 {
            let (grid, sorted_pos) = sorted(&pos, 2.1 * L0);
            pos = sorted_pos;
            // The frame stays put: only the interior moves.
            let role: Vec<FluidRole> = pos
                .iter()
                .map(|p| {
                    if p.x > 0.015 && p.x < 0.065 && p.y > 0.015 && p.y < 0.065 {
                        FluidRole::Fluid
                    } else {
                        FluidRole::Wall
                    }
                })
                .collect();
            let shift = interior_shifts(&grid, &pos, &role, 2e-3);
            for (p, s) in pos.iter_mut().zip(&shift) {
                *p += *s;
            }
        }
        let after = spread(&pos);
        assert!(after < 0.6 * before, "spread {before} → {after}");
    }
}
