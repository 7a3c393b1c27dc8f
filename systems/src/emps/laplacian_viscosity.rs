//! Viscous term by the Laplacian model, eq. 12:
//!
//! `⟨∇²u⟩_i = 2d/(λ0 n0) Σ_{j≠i} (u_j − u_i) w(|r_j − r_i|)`,
//!
//! with `w` of eq. 5 at the Laplacian radius and its own `n0`, `λ0`. Wall and dummy
//! particles enter with their (zero) velocity: the no-slip condition. The weights are
//! single precision (relative error a few 1e-7), the sums double: the pass weighs the
//! most pairs of the step, and in double precision their roots and divisions bound it
//! ([`crate::kernels::NumberDensityWeight::single_precision_weights_of_squared`]).

use rayon::prelude::*;

use crate::emps::DIMENSIONS;
use crate::kernels::NumberDensityWeight;
use crate::neighbors::CellGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Adds `ν ⟨∇²u⟩_i` (m/s²) to the acceleration of every fluid particle.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn add_viscous_acceleration(
    grid: &CellGrid,
    position: &[Vector],
    velocity: &[Vector],
    role: &[FluidRole],
    weight: NumberDensityWeight,
    n0_laplacian: Real,
    lambda0: Real,
    kinematic_viscosity: Real,
    acceleration: &mut [Vector],
) {
    let factor = kinematic_viscosity * 2.0 * DIMENSIONS / (lambda0 * n0_laplacian);
    // The released grains, in the lists until their next build, are filtered with the
    // distances: cheaper than a test in each visit. With none released (water alone,
    // or sand all on the bed), no filter: a load and a test less per candidate.
    let laplacian = Laplacian {
        grid,
        position,
        velocity,
        role,
        weight,
        factor,
    };
    if FluidRole::any_ignored(role) {
        laplacian.add_to(acceleration, |j| role[j].counts_in_number_density());
    } else {
        laplacian.add_to(acceleration, |_| true);
    }
}

/// What the viscous term of a particle reads; `factor` is `ν 2d/(λ0 n0)`.
struct Laplacian<'a> {
    grid: &'a CellGrid,
    position: &'a [Vector],
    velocity: &'a [Vector],
    role: &'a [FluidRole],
    weight: NumberDensityWeight,
    factor: Real,
}

impl Laplacian<'_> {
    /// Adds `factor Σ_j (u_j − u_i) w(r_ij)` over the neighbours `j` that `among`
    /// keeps to the acceleration of every fluid particle.
    #[inline(always)]
    fn add_to(&self, acceleration: &mut [Vector], among: impl Fn(usize) -> bool + Sync) {
        let (velocity, weight) = (self.velocity, self.weight);
        acceleration
            .par_iter_mut()
            .with_min_len(MIN_PARTICLES_PER_TASK)
            .enumerate()
            .for_each(|(i, a)| {
                if self.role[i] != FluidRole::Fluid {
                    return;
                }
                let ui = velocity[i];
                let mut laplacian = Vector::ZERO;
                self.grid.for_each_weighted_neighbor(
                    self.position,
                    i,
                    weight.re,
                    &among,
                    |block: &mut [Real]| weight.single_precision_weights_of_squared(block),
                    |j, _, w| laplacian += (velocity[j] - ui) * w,
                );
                *a += laplacian * self.factor;
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::reference::ReferenceDensities;
    use crate::kernels::GradientWeight;
    use crate::kernels::PAIR_WEIGHT_TOLERANCE;

    /// For a quadratic field `u = (y², 0)` the Laplacian is `(2, 0)`; on a full lattice
    /// eq. 12 with the lattice's own `λ0` and `n0` reproduces it.
    #[test]
    fn laplacian_of_a_quadratic_field_is_exact_on_a_full_lattice() {
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 3.1 * l0 };
        let refs = ReferenceDensities::square_lattice(
            l0,
            NumberDensityWeight { re: 2.1 * l0 },
            GradientWeight { re: 2.1 * l0 },
            w,
        );
        let mut pos = Vec::new();
        for i in 0..9 {
            for j in 0..9 {
                pos.push(Vector::new(i as Real, j as Real) * l0);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.01), Vector::splat(0.1), w.re, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let centre_at = Vector::splat(0.04);
        let vel: Vec<Vector> = pos
            .iter()
            .map(|x| {
                let y = x.y - centre_at.y;
                let x_ = x.x - centre_at.x;
                Vector::new(y * y + x_ * x_, 0.0)
            })
            .collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let mut acc = vec![Vector::ZERO; pos.len()];
        add_viscous_acceleration(
            &grid,
            &pos,
            &vel,
            &role,
            w,
            refs.n0_laplacian,
            refs.lambda0,
            1.0,
            &mut acc,
        );
        let c = pos
            .iter()
            .position(|x| (*x - centre_at).length() < 1e-9)
            .unwrap();
        // ∇²(x² + y²) = 4; the isotropic lattice model is exact for this field.
        // To the single-precision weights.
        assert!(
            (acc[c].x - 4.0).abs() < 4.0 * PAIR_WEIGHT_TOLERANCE,
            "{}",
            acc[c].x
        );
        assert!(acc[c].y.abs() < 1e-12);
    }

    /// A released grain (`Ignored`) beside a fluid particle, still in its list, moves
    /// the Laplacian no more than an empty slot: by list and by scan.
    #[test]
    fn released_grains_do_not_enter_the_laplacian() {
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 3.1 * l0 };
        let mut pos = Vec::new();
        for i in 0..7 {
            for j in 0..7 {
                pos.push(Vector::new(i as Real, j as Real) * l0);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.01), Vector::splat(0.08), w.re, 0.003);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let at = |point: Vector| {
            pos.iter()
                .position(|x| (*x - point).length() < 1e-9)
                .unwrap()
        };
        let (centre, grain) = (at(Vector::splat(0.03)), at(Vector::new(0.04, 0.03)));
        let mut vel: Vec<Vector> = pos.iter().map(|x| Vector::new(x.y * x.y, 0.0)).collect();
        vel[grain] = Vector::new(50.0, -50.0);
        let mut role = vec![FluidRole::Fluid; pos.len()];
        role[grain] = FluidRole::Ignored;
        let laplacian = |grid: &CellGrid, role: &[FluidRole], vel: &[Vector]| {
            let mut acc = vec![Vector::ZERO; pos.len()];
            add_viscous_acceleration(grid, &pos, vel, role, w, 1.0, 1.0, 1.0, &mut acc);
            acc[centre]
        };
        let mut listed = grid.clone();
        listed.build_lists(&pos, |_, _| true);
        // The reference: the same slot at the centre's own velocity adds nothing.
        let mut still = vel.clone();
        still[grain] = vel[centre];
        let reference = laplacian(&grid, &vec![FluidRole::Fluid; pos.len()], &still);
        for grid in [&grid, &listed] {
            assert_eq!(laplacian(grid, &role, &vel), reference);
        }
    }
}
