//! Reference values of the particle interaction models, computed once at start-up
//! from a perfect square lattice of spacing `l0` around an interior particle:
//!
//! - `n0 = Σ_j w(|r_j|)` at the number-density radius (eq. 6, incompressible state);
//! - `ng0 = Σ_j wg(|r_j|)` at the gradient radius (eq. 11);
//! - `n0_laplacian` and `λ0 = Σ_j |r_j|² w(|r_j|) / Σ_j w(|r_j|)` at the Laplacian
//!   radius (eq. 12).
//!
//! The sums run over lattice offsets `l0 (i, j)`, `(i, j) ≠ 0`.

use crate::kernels::{GradientWeight, NumberDensityWeight, Weight};
use crate::real::Real;

/// Reference densities of the E-MPS models.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceDensities {
    /// `n0`: number density of the lattice at the number-density radius.
    pub n0: Real,
    /// `ng0`: sum of the gradient weight over the lattice.
    pub ng0: Real,
    /// Number density of the lattice at the Laplacian radius.
    pub n0_laplacian: Real,
    /// `λ0` (m²): weighted mean of the squared distance at the Laplacian radius.
    pub lambda0: Real,
}

impl ReferenceDensities {
    /// Reference values of a square lattice of spacing `spacing` (m).
    pub fn square_lattice(
        spacing: Real,
        density: NumberDensityWeight,
        gradient: GradientWeight,
        laplacian: NumberDensityWeight,
    ) -> Self {
        let n0_laplacian = square_lattice_sum(spacing, laplacian.re, |r| laplacian.weight(r));
        Self {
            n0: square_lattice_sum(spacing, density.re, |r| density.weight(r)),
            ng0: square_lattice_sum(spacing, gradient.re, |r| gradient.weight(r)),
            n0_laplacian,
            lambda0: square_lattice_sum(spacing, laplacian.re, |r| r * r * laplacian.weight(r))
                / n0_laplacian,
        }
    }
}

/// `Σ f(|r|)` over the offsets `spacing (i, j) ≠ 0` of a square lattice with
/// `|r| < radius`.
pub fn square_lattice_sum(spacing: Real, radius: Real, f: impl Fn(Real) -> Real) -> Real {
    let reach = (radius / spacing).ceil() as i32 + 1;
    let mut sum = 0.0;
    for i in -reach..=reach {
        for j in -reach..=reach {
            let r = spacing * ((i * i + j * j) as Real).sqrt();
            if (i, j) != (0, 0) && r < radius {
                sum += f(r);
            }
        }
    }
    sum
}

/// `Σ f(|r|)` over the offsets `r ≠ 0` of a hexagonal (triangular) packing of spacing
/// `spacing` with `|r| < radius`: `spacing (i + j/2, j √3/2)`. With the number-density
/// weight this is `ns0` of eq. 8, the reference of a packed bed.
pub fn hexagonal_lattice_sum(spacing: Real, radius: Real, f: impl Fn(Real) -> Real) -> Real {
    let reach = (radius / spacing).ceil() as i32 + 2;
    let mut sum = 0.0;
    for i in -reach..=reach {
        for j in -reach..=reach {
            let x = spacing * (i as Real + 0.5 * j as Real);
            let y = spacing * (j as Real * 3f64.sqrt() / 2.0);
            let r = (x * x + y * y).sqrt();
            if (i, j) != (0, 0) && r < radius {
                sum += f(r);
            }
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_values_of_re_2_1_match_the_hand_sum() {
        // Within 2.1 l0 a square lattice has 4 neighbours at l0, 4 at √2 l0, 4 at 2 l0.
        let l0 = 0.01;
        let re = 2.1 * l0;
        let w = |r: Real| re / r + r / re - 2.0;
        let expected = 4.0 * (w(l0) + w(2f64.sqrt() * l0) + w(2.0 * l0));
        let refs = ReferenceDensities::square_lattice(
            l0,
            NumberDensityWeight { re },
            GradientWeight { re },
            NumberDensityWeight { re: 3.1 * l0 },
        );
        assert!((refs.n0 - expected).abs() < 1e-12 * expected);
        let wg = |r: Real| re / r - r / re;
        let expected_g = 4.0 * (wg(l0) + wg(2f64.sqrt() * l0) + wg(2.0 * l0));
        assert!((refs.ng0 - expected_g).abs() < 1e-12 * expected_g);
    }

    #[test]
    fn hexagonal_packing_has_six_nearest_neighbours() {
        // Within 1.1 d: the six touching neighbours only; within 1.8 d, six more at √3 d.
        assert_eq!(hexagonal_lattice_sum(1.0, 1.1, |_| 1.0), 6.0);
        assert_eq!(hexagonal_lattice_sum(1.0, 1.8, |_| 1.0), 12.0);
        assert_eq!(hexagonal_lattice_sum(1.0, 2.01, |_| 1.0), 18.0);
    }

    #[test]
    fn lambda0_is_a_mean_squared_distance_inside_the_radius() {
        let l0 = 0.005;
        let refs = ReferenceDensities::square_lattice(
            l0,
            NumberDensityWeight { re: 2.1 * l0 },
            GradientWeight { re: 2.1 * l0 },
            NumberDensityWeight { re: 3.1 * l0 },
        );
        assert!(refs.lambda0 > l0 * l0 && refs.lambda0 < (3.1 * l0).powi(2));
        // n0 scales with nothing: the weights are functions of r/re only.
        let coarse = ReferenceDensities::square_lattice(
            2.0 * l0,
            NumberDensityWeight { re: 4.2 * l0 },
            GradientWeight { re: 4.2 * l0 },
            NumberDensityWeight { re: 6.2 * l0 },
        );
        assert!((coarse.n0 - refs.n0).abs() < 1e-12);
        assert!((coarse.lambda0 / refs.lambda0 - 4.0).abs() < 1e-12);
    }
}
