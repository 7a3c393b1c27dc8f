//! Weight functions of the particle interaction models.
//!
//! - eq. 5, number density and Laplacian: `w(r) = re/r + r/re − 2` for `r < re`;
//! - eq. 10, pressure gradient: `wg(r) = re/r − r/re` for `r < re`;
//! - eq. 20 as corrected in physics.md, local averages: `ws(r) = 1 − 5x⁴ + 4x⁵`,
//!   `x = r/re` (the printed `4x⁵ − 5x⁴ − 1` is not zero at `re`).
//!
//! All vanish at and beyond `re`. `w` and `wg` are singular at `r → 0`, which repels
//! particles that come too close; `ws` is smooth and finite, used for averaging.

use crate::real::Real;

/// A radial weight with compact support.
pub trait Weight: Copy + Send + Sync {
    /// Effective radius `re` (m): the weight is zero for `r >= re`.
    fn radius(&self) -> Real;
    /// Weight at distance `r` (m), for `0 < r < re`; callers skip `r >= re`.
    fn weight(&self, r: Real) -> Real;
    /// [`Self::weight`] from the squared distance `r²` (m²): the form of the pair
    /// passes, which evaluate it in bulk
    /// ([`crate::neighbors::CellGrid::for_each_weighted_neighbor`]).
    #[inline(always)]
    fn weight_of_squared(&self, distance_squared: Real) -> Real {
        self.weight(distance_squared.sqrt())
    }
}

/// Eq. 5 (Yamada et al. 2013): number density and viscosity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NumberDensityWeight {
    /// Effective radius (m).
    pub re: Real,
}

impl Weight for NumberDensityWeight {
    #[inline]
    fn radius(&self) -> Real {
        self.re
    }
    #[inline]
    fn weight(&self, r: Real) -> Real {
        // `1 / re` is loop-invariant and hoisted: one division per pair, not two.
        self.re / r + r * (1.0 / self.re) - 2.0
    }
}

/// Eq. 10 (Yamada et al. 2013): pressure gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradientWeight {
    /// Effective radius (m).
    pub re: Real,
}

impl Weight for GradientWeight {
    #[inline]
    fn radius(&self) -> Real {
        self.re
    }
    #[inline]
    fn weight(&self, r: Real) -> Real {
        self.re / r - r * (1.0 / self.re)
    }
}

impl GradientWeight {
    /// `wg(r) / r²` (1/m²), the factor of eq. 11, with one division.
    #[inline]
    pub fn weight_over_r_squared(&self, r: Real) -> Real {
        let inverse = 1.0 / r;
        (self.re * inverse - r * (1.0 / self.re)) * inverse * inverse
    }

    /// [`Self::weight_over_r_squared`] from the squared distance `r²` (m²): the form
    /// of the pair passes.
    #[inline(always)]
    pub fn weight_over_squared(&self, distance_squared: Real) -> Real {
        self.weight_over_r_squared(distance_squared.sqrt())
    }
}

/// Eq. 20, corrected: smooth weight for local averages (fluid velocity at a solid,
/// probes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmoothWeight {
    /// Effective radius (m).
    pub re: Real,
}

impl Weight for SmoothWeight {
    #[inline]
    fn radius(&self) -> Real {
        self.re
    }
    #[inline]
    fn weight(&self, r: Real) -> Real {
        let x = r / self.re;
        let x4 = x * x * x * x;
        1.0 - 5.0 * x4 + 4.0 * x4 * x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_weight_vanishes_at_the_effective_radius() {
        let re = 0.021;
        assert!(NumberDensityWeight { re }.weight(re).abs() < 1e-15);
        assert!(GradientWeight { re }.weight(re).abs() < 1e-15);
        assert!(SmoothWeight { re }.weight(re).abs() < 1e-15);
    }

    #[test]
    fn smooth_weight_is_one_at_the_centre_and_flat_at_both_ends() {
        let ws = SmoothWeight { re: 1.0 };
        assert!((ws.weight(1e-9) - 1.0).abs() < 1e-12);
        // dws/dr = (−20x³ + 20x⁴)/re: zero at x = 0 and x = 1.
        let h = 1e-6;
        let slope_end = (ws.weight(1.0) - ws.weight(1.0 - h)) / h;
        assert!(slope_end.abs() < 1e-4, "slope at re: {slope_end}");
    }

    #[test]
    fn number_density_weight_matches_eq5_at_half_radius() {
        // re/r + r/re − 2 at r = re/2: 2 + 0.5 − 2 = 0.5.
        assert!((NumberDensityWeight { re: 3.0 }.weight(1.5) - 0.5).abs() < 1e-15);
        // re/r − r/re at r = re/2: 2 − 0.5 = 1.5.
        assert!((GradientWeight { re: 3.0 }.weight(1.5) - 1.5).abs() < 1e-15);
        let over_r2 = GradientWeight { re: 3.0 }.weight_over_r_squared(1.5);
        assert!((over_r2 - 1.5 / 2.25).abs() < 1e-15);
    }

    /// The pair passes' forms from `r²` are the definitions to the bit: the root of a
    /// correctly rounded square is the number squared.
    #[test]
    fn weights_of_the_squared_distance_are_the_weights_of_the_distance() {
        let (w, wg) = (
            NumberDensityWeight { re: 0.021 },
            GradientWeight { re: 0.021 },
        );
        for k in 1..1000 {
            let r = 0.021 * k as Real / 1000.0;
            assert_eq!(w.weight_of_squared(r * r), w.weight(r));
            assert_eq!(wg.weight_over_squared(r * r), wg.weight_over_r_squared(r));
        }
    }
}
