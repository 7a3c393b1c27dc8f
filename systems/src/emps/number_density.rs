//! Particle number density, eqs. 5, 6 and 8:
//!
//! `n_i = Σ_{j≠i} s_j w(|r_j − r_i|)`, with `w(r) = re/r + r/re − 2` (eq. 5) and the
//! contribution factor `s_j` = 1 for fluid and wall particles and `n0/ns0` for
//! bed-bound sand (eq. 8), so that a packed bed looks as dense as a lattice wall.
//! Computed for the particles that carry pressure (fluid and wall).
//!
//! The same pass records, for each fluid particle, the distance to its nearest
//! neighbour seen by the water: the stability monitor's clustering criterion then costs
//! no neighbour scan of its own.

use rayon::prelude::*;

use crate::kernels::{NumberDensityWeight, Weight};
use crate::neighbors::CellGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Writes the number density (dimensionless) of every pressure-carrying particle into
/// `number_density` (other slots get 0), and into `nearest_neighbor` the distance (m)
/// from each fluid particle to its closest neighbour seen by the water at full wall
/// presence, `re` when none is closer (other slots get `re`).
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn number_density(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    density_scale: &[Real],
    wall_presence: &[Real],
    weight: NumberDensityWeight,
    number_density: &mut [Real],
    nearest_neighbor: &mut [Real],
) {
    number_density
        .par_iter_mut()
        .zip(nearest_neighbor.par_iter_mut())
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, (n, nearest))| {
            *n = 0.0;
            *nearest = weight.re;
            if !role[i].carries_pressure() {
                return;
            }
            let is_fluid = role[i] == FluidRole::Fluid;
            grid.for_each_neighbor(position, i, weight.re, |j, _, r| {
                if role[j].counts_in_number_density() {
                    *n += density_scale[j] * weight.weight(r);
                    // A re-deposited grain still growing into the bed is not yet a
                    // wall: the water it displaces is moving aside.
                    if is_fluid && wall_presence[j] == 1.0 {
                        *nearest = nearest.min(r);
                    }
                }
            });
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::reference::square_lattice_sum;

    #[test]
    fn interior_lattice_particle_has_the_reference_number_density() {
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 2.1 * l0 };
        let mut pos = Vec::new();
        for i in 0..9 {
            for j in 0..9 {
                pos.push(Vector::new(i as Real, j as Real) * l0);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.01), Vector::splat(0.1), w.re, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let scale = vec![1.0; pos.len()];
        let mut n = vec![0.0; pos.len()];
        let mut nearest = vec![0.0; pos.len()];
        number_density(&grid, &pos, &role, &scale, &scale, w, &mut n, &mut nearest);
        let centre = pos
            .iter()
            .position(|p| (*p - Vector::splat(0.04)).length() < 1e-9)
            .unwrap();
        let n0 = square_lattice_sum(l0, w.re, |r| w.weight(r));
        assert!((n[centre] - n0).abs() < 1e-12 * n0);
        // A corner particle sees a quarter of the lattice (plus the two half axes).
        let corner = pos.iter().position(|p| p.length() < 1e-9).unwrap();
        assert!(n[corner] < 0.5 * n0);
        assert!(nearest.iter().all(|&r| (r - l0).abs() < 1e-12));
    }
}
