//! Weakly compressible pressure and its gradient (Oochi et al. 2010; weights of
//! Yamada et al. 2013):
//!
//! - eq. 9: `P_i = c² ρ0/n0 (n_i − n0)` where `n_i > n0`, else `0`. The clamp at zero
//!   makes the free surface without a detection step;
//! - eq. 10: `wg(r) = re/r − r/re`;
//! - eq. 11: `⟨∇P⟩_i = d/ng0 Σ_{j≠i} (P_j + P_i)(r_j − r_i)/|r_j − r_i|² wg(|r_j − r_i|)`,
//!   summed over the pressure-carrying neighbours (fluid and wall, not dummy), each
//!   term weighted by the neighbour's wall presence (1 but for a re-deposited grain
//!   growing into the bed, [`crate::coupling::redeposition`]).
//!
//! The `(P_i + P_j)` form is repulsive for any positive pressures, which keeps
//! particles apart; physics.md notes that it over-pushes where neighbourhoods are
//! one-sided, so a still tank settles a few per cent below `ρ g h`.

use rayon::prelude::*;

use crate::emps::DIMENSIONS;
use crate::kernels::{GradientWeight, in_bulk};
use crate::neighbors::CellGrid;
use crate::parallel::{MIN_PARTICLES_PER_TASK, SCAN_CHUNK, any_of};
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Eq. 9: pressure (Pa) from number density `n` for sound speed `c` (m/s), rest
/// density `rho0` (kg/m³) and reference number density `n0`.
#[inline]
pub fn equation_of_state(n: Real, n0: Real, sound_speed: Real, rest_density: Real) -> Real {
    // A maximum, not a branch: near n0 (the whole interior of still or slow water)
    // the sign of `n − n0` is a coin toss, and a branch on it mispredicted. The same
    // numbers: `n − n0` is +0 where they are equal, and a NaN density gives 0 either
    // way.
    (sound_speed * sound_speed * rest_density / n0 * (n - n0)).max(0.0)
}

/// Writes eq. 9 for every pressure-carrying particle; others get 0.
pub fn pressure(
    role: &[FluidRole],
    number_density: &[Real],
    n0: Real,
    sound_speed: Real,
    rest_density: Real,
    pressure: &mut [Real],
) {
    pressure
        .par_iter_mut()
        .with_min_len(SCAN_CHUNK)
        .enumerate()
        .for_each(|(i, p)| {
            *p = if role[i].carries_pressure() {
                equation_of_state(number_density[i], n0, sound_speed, rest_density)
            } else {
                0.0
            };
        });
}

/// How eq. 11's pair terms `t_ij = (P_j + P_i) r_ij wg/|r_ij|²` become the pressure
/// acceleration `−⟨∇P⟩_i/ρ0`: through the paper's scalar `d/ng0`
/// ([`ReferenceNormalisation`]) or a per-particle matrix (the corrected gradient,
/// [`crate::emps::khayyer_gotoh2011_gradient`]).
pub trait GradientNormalisation: Sync {
    /// What the neighbour loop accumulates.
    type Sum: Copy + Default;
    /// Adds neighbour `j`'s pair term (Pa/m).
    fn add(&self, sum: &mut Self::Sum, j: usize, term: Vector);
    /// `−⟨∇P⟩_i/ρ0` (m/s²) from particle `i`'s accumulated sum.
    fn acceleration(&self, i: usize, sum: Self::Sum) -> Vector;
}

/// Eq. 11 as printed: `⟨∇P⟩_i = d/ng0 Σ_j t_ij`.
pub struct ReferenceNormalisation {
    /// `−d/(ng0 ρ0)`.
    factor: Real,
}

impl ReferenceNormalisation {
    /// For the lattice reference `ng0` of the gradient weight and the rest density
    /// `rest_density` (kg/m³).
    pub fn new(ng0: Real, rest_density: Real) -> Self {
        Self {
            factor: -DIMENSIONS / (ng0 * rest_density),
        }
    }
}

impl GradientNormalisation for ReferenceNormalisation {
    type Sum = Vector;

    #[inline]
    fn add(&self, sum: &mut Vector, _j: usize, term: Vector) {
        *sum += term;
    }

    #[inline]
    fn acceleration(&self, _i: usize, sum: Vector) -> Vector {
        sum * self.factor
    }
}

/// Calls `visit(j, x_j − x_i, wg(r)/r²)` (1/m²) for the neighbours `j` of slot `i`
/// within the gradient radius that carry pressure: the terms of eq. 11 and of its
/// corrective matrix.
#[inline(always)]
pub fn for_each_pressure_neighbor(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    weight: GradientWeight,
    i: usize,
    mut visit: impl FnMut(usize, Vector, Real),
) {
    grid.for_each_weighted_neighbor(
        position,
        i,
        weight.re,
        |_| true,
        in_bulk(|r2| weight.weight_over_squared(r2)),
        |j, offset, weight_over_r_squared| {
            // Tested here, not with the distances: there it was 2 % slower (the
            // dummies are few but everywhere along the walls).
            if role[j].carries_pressure() {
                visit(j, offset, weight_over_r_squared);
            }
        },
    );
}

/// Writes `−⟨∇P⟩_i / ρ0` (m/s², eq. 11 under `normalisation`) of every fluid particle
/// into `acceleration`; other slots get zero.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn pressure_acceleration<N: GradientNormalisation>(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    wall_presence: &[Real],
    pressure: &[Real],
    weight: GradientWeight,
    normalisation: &N,
    acceleration: &mut [Vector],
) {
    // Where every presence is 1 (no re-deposited grain is growing into the bed), its
    // product is exact without it: a load less per neighbour.
    if !any_of(wall_presence, |&presence| presence != 1.0) {
        let full = |_| 1.0;
        add_pressure_acceleration(
            grid,
            position,
            role,
            full,
            pressure,
            weight,
            normalisation,
            acceleration,
        );
    } else {
        let presence = |j: usize| wall_presence[j];
        add_pressure_acceleration(
            grid,
            position,
            role,
            presence,
            pressure,
            weight,
            normalisation,
            acceleration,
        );
    }
}

/// [`pressure_acceleration`] with `presence(j)` the wall presence of slot `j`.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
#[inline(always)]
fn add_pressure_acceleration<N: GradientNormalisation>(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    presence: impl Fn(usize) -> Real + Sync,
    pressure: &[Real],
    weight: GradientWeight,
    normalisation: &N,
    acceleration: &mut [Vector],
) {
    acceleration
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, a)| {
            *a = Vector::ZERO;
            if role[i] != FluidRole::Fluid {
                return;
            }
            let pi = pressure[i];
            let mut sum = N::Sum::default();
            for_each_pressure_neighbor(grid, position, role, weight, i, |j, offset, w_over_r2| {
                let term = offset * (presence(j) * (pressure[j] + pi) * w_over_r2);
                normalisation.add(&mut sum, j, term);
            });
            *a = normalisation.acceleration(i, sum);
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::reference::square_lattice_sum;
    use crate::kernels::Weight;

    #[test]
    fn pressure_is_zero_below_the_reference_density() {
        assert_eq!(equation_of_state(9.9, 10.0, 15.0, 1000.0), 0.0);
        // 1 % compression at c = 15 m/s: c² ρ0 · 0.01 = 2250 Pa.
        assert!((equation_of_state(10.1, 10.0, 15.0, 1000.0) - 2250.0).abs() < 1e-9);
        // At the reference exactly, and for a NaN density: a positive zero, as the
        // printed clamp gives (the maximum must not pass on a −0 or the NaN).
        for n in [10.0, Real::NAN, Real::NEG_INFINITY] {
            assert_eq!(equation_of_state(n, 10.0, 15.0, 1000.0).to_bits(), 0);
        }
        assert_eq!(
            equation_of_state(Real::INFINITY, 10.0, 15.0, 1000.0),
            Real::INFINITY
        );
    }

    /// On a full lattice, eq. 11 applied to a linear field `P = P_c + a·r` returns `a`
    /// (the constant part cancels by symmetry): the discrete gradient is consistent.
    #[test]
    fn gradient_of_a_linear_field_is_exact_on_a_full_lattice() {
        let l0 = 0.01;
        let w = GradientWeight { re: 2.1 * l0 };
        let ng0 = square_lattice_sum(l0, w.re, |r| w.weight(r));
        let slope = Vector::new(300.0, -9810.0); // Pa/m
        let mut pos = Vec::new();
        for i in 0..7 {
            for j in 0..7 {
                pos.push(Vector::new(i as Real, j as Real) * l0);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.01), Vector::splat(0.08), w.re, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let centre_at = Vector::splat(0.03);
        let p: Vec<Real> = pos
            .iter()
            .map(|x| 5000.0 + slope.dot(*x - centre_at))
            .collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let mut acc = vec![Vector::ZERO; pos.len()];
        let presence = vec![1.0; pos.len()];
        let norm = ReferenceNormalisation::new(ng0, 1000.0);
        pressure_acceleration(&grid, &pos, &role, &presence, &p, w, &norm, &mut acc);
        let c = pos
            .iter()
            .position(|x| (*x - centre_at).length() < 1e-9)
            .unwrap();
        // The (P_i + P_j) form equals the exact gradient for a linear field; the 2 P_i
        // part sums to zero over the symmetric lattice.
        let expected = -slope / 1000.0;
        assert!(
            (acc[c] - expected).length() < 1e-9 * expected.length(),
            "{:?}",
            acc[c]
        );
        // Neighbours at half presence (re-deposited grains growing into the bed) give
        // half of each term, so half the gradient.
        let half = vec![0.5; pos.len()];
        let mut acc_half = vec![Vector::ZERO; pos.len()];
        pressure_acceleration(&grid, &pos, &role, &half, &p, w, &norm, &mut acc_half);
        assert!(
            (acc_half[c] - 0.5 * acc[c]).length() < 1e-12 * expected.length(),
            "{:?}",
            acc_half[c]
        );
    }
}
