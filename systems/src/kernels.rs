//! Weight functions of the particle interaction models.
//!
//! - eq. 5, number density and Laplacian: `w(r) = re/r + r/re − 2` for `r < re`;
//! - eq. 10, pressure gradient: `wg(r) = re/r − r/re` for `r < re`;
//! - eq. 20 as corrected in physics.md, local averages: `ws(r) = 1 − 5x⁴ + 4x⁵`,
//!   `x = r/re` (the printed `4x⁵ − 5x⁴ − 1` is not zero at `re`).
//!
//! The viscosity's pass evaluates eq. 5 in single precision, four pairs at a time
//! ([`NumberDensityWeight::single_precision_weights_of_squared`]); every other pass in double.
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

impl NumberDensityWeight {
    /// [`Weight::weight_of_squared`] in place over a block of squared distances
    /// (m², each below `re²`), in single precision (`in_single_precision`): the
    /// form of the viscosity's pass (eq. 12).
    #[inline(always)]
    pub fn single_precision_weights_of_squared(&self, block: &mut [Real]) {
        let re = Lanes::splat(self.re as f32);
        // `(re − r)²/(re r)`, with `re − r = (re² − r²)/(re + r)`: no cancellation
        // near `re`, where the printed form subtracts numbers near 2.
        in_single_precision(block, self.re * self.re, |distance_squared, deficit| {
            let r = distance_squared.sqrt();
            let sum = re + r;
            deficit * deficit / (sum * sum * (re * r))
        });
    }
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

/// A kernel of the squared distance as the pair passes take it: applied in place to a
/// block of squared distances (m²), one after the other, which the compiler
/// vectorises ([`crate::neighbors::CellGrid::for_each_weighted_neighbor`]).
#[inline(always)]
pub fn in_bulk(kernel: impl Fn(Real) -> Real) -> impl Fn(&mut [Real]) {
    move |block| block.iter_mut().for_each(|entry| *entry = kernel(*entry))
}

/// Relative accuracy of the viscosity's weights, which are single precision
/// (`in_single_precision`): what their sums match the double-precision
/// definition to.
pub const PAIR_WEIGHT_TOLERANCE: Real = 1e-6;

/// `block[k] ← weight(r², re² − r²)` for the squared distances `r² = block[k]`
/// (m²), the weight in single precision from the difference taken in double.
///
/// The viscosity's pass (eq. 12) weighs the most pairs of the step (28 per particle
/// of a lattice at `3.1 l0`), and a root and a division per pair in double precision
/// occupied the divider: in single precision it does four of each in about the time
/// of two, and the dam break's step took 14 % less time (40 k, 1 thread). The
/// weights' relative error is then a few 1e-7 (`PAIR_WEIGHT_TOLERANCE`), on a term
/// that a still tank does not feel; the difference `re² − r²` is exact to double
/// precision, so that no weight loses digits near `re`; and a pair's weight depends
/// only on `r²`, the same to the bit from either particle, so the pair terms stay
/// antisymmetric. The number density and the gradient stay in double precision:
/// with their weights in single precision too (no faster), the still tank with the
/// corrected gradient (`tests/hydrostatic.rs`) read 4.4 % below the weight of the
/// water above one probe, against its 3 % tolerance.
#[inline(always)]
fn in_single_precision(
    block: &mut [Real],
    re_squared: Real,
    weight: impl Fn(Lanes, Lanes) -> Lanes,
) {
    let four = |entries: &mut [Real; 4]| {
        let deficit = entries.map(|distance_squared| re_squared - distance_squared);
        *entries = weight(Lanes::from(*entries), Lanes::from(deficit)).to_f64();
    };
    let mut chunks = block.as_chunks_mut::<4>();
    for chunk in chunks.0.iter_mut() {
        four(chunk);
    }
    let rest = &mut chunks.1;
    if !rest.is_empty() {
        // Padded with a distance inside the support, whose weight is discarded.
        let mut padded = [0.25 * re_squared; 4];
        padded[..rest.len()].copy_from_slice(rest);
        four(&mut padded);
        rest.copy_from_slice(&padded[..rest.len()]);
    }
}

use lanes::Lanes;

/// Four single-precision numbers that compute together: one SSE register on x86-64
/// (the compiler, left to itself, filled two of its four lanes), an array elsewhere.
/// Each operation rounds as IEEE 754 prescribes, so both give the same bits.
mod lanes {
    use std::ops::{Add, Div, Mul};

    use crate::real::Real;

    #[cfg(target_arch = "x86_64")]
    use std::arch::x86_64::{
        __m128, _mm_add_ps, _mm_cvtpd_ps, _mm_cvtps_pd, _mm_div_ps, _mm_loadu_pd, _mm_movehl_ps,
        _mm_movelh_ps, _mm_mul_ps, _mm_set1_ps, _mm_sqrt_ps, _mm_storeu_pd,
    };

    /// Four `f32` lanes.
    #[cfg(target_arch = "x86_64")]
    #[derive(Clone, Copy)]
    pub struct Lanes(__m128);

    /// Four `f32` lanes.
    #[cfg(not(target_arch = "x86_64"))]
    #[derive(Clone, Copy)]
    pub struct Lanes([f32; 4]);

    // SSE and SSE2 are part of every x86-64 processor: the intrinsics need no
    // detection at run time.
    #[cfg(target_arch = "x86_64")]
    impl Lanes {
        /// Every lane `value`.
        #[inline(always)]
        pub fn splat(value: f32) -> Self {
            // SAFETY: SSE is part of every x86-64 processor.
            Self(unsafe { _mm_set1_ps(value) })
        }

        /// The four lanes rounded from double precision.
        #[inline(always)]
        pub fn from(values: [Real; 4]) -> Self {
            // SAFETY: both loads read two of the array's four `f64`; SSE2 is part of
            // every x86-64 processor.
            unsafe {
                let (low, high) = (
                    _mm_loadu_pd(values.as_ptr()),
                    _mm_loadu_pd(values.as_ptr().add(2)),
                );
                Self(_mm_movelh_ps(_mm_cvtpd_ps(low), _mm_cvtpd_ps(high)))
            }
        }

        /// The four lanes in double precision (exact).
        #[inline(always)]
        pub fn to_f64(self) -> [Real; 4] {
            let mut values = [0.0; 4];
            // SAFETY: both stores write two of the array's four `f64`; SSE2 is part
            // of every x86-64 processor.
            unsafe {
                _mm_storeu_pd(values.as_mut_ptr(), _mm_cvtps_pd(self.0));
                _mm_storeu_pd(
                    values.as_mut_ptr().add(2),
                    _mm_cvtps_pd(_mm_movehl_ps(self.0, self.0)),
                );
            }
            values
        }

        /// The square root of each lane.
        #[inline(always)]
        pub fn sqrt(self) -> Self {
            // SAFETY: SSE is part of every x86-64 processor.
            Self(unsafe { _mm_sqrt_ps(self.0) })
        }
    }

    #[cfg(not(target_arch = "x86_64"))]
    impl Lanes {
        /// Every lane `value`.
        #[inline(always)]
        pub fn splat(value: f32) -> Self {
            Self([value; 4])
        }

        /// The four lanes rounded from double precision.
        #[inline(always)]
        pub fn from(values: [Real; 4]) -> Self {
            Self(values.map(|value| value as f32))
        }

        /// The four lanes in double precision (exact).
        #[inline(always)]
        pub fn to_f64(self) -> [Real; 4] {
            self.0.map(Real::from)
        }

        /// The square root of each lane.
        #[inline(always)]
        pub fn sqrt(self) -> Self {
            Self(self.0.map(f32::sqrt))
        }
    }

    macro_rules! lanewise {
        ($trait:ident, $method:ident, $intrinsic:ident, $op:tt) => {
            impl $trait for Lanes {
                type Output = Lanes;
                #[inline(always)]
                fn $method(self, other: Lanes) -> Lanes {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: SSE is part of every x86-64 processor.
                    return Lanes(unsafe { $intrinsic(self.0, other.0) });
                    #[cfg(not(target_arch = "x86_64"))]
                    return Lanes(std::array::from_fn(|k| self.0[k] $op other.0[k]));
                }
            }
        };
    }
    lanewise!(Add, add, _mm_add_ps, +);
    lanewise!(Mul, mul, _mm_mul_ps, *);
    lanewise!(Div, div, _mm_div_ps, /);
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

    /// The viscosity's single-precision weights are eq. 5 to `PAIR_WEIGHT_TOLERANCE`
    /// of the weight over the whole support, near `re` too, for blocks of any
    /// length; and they are the single-precision arithmetic of their formula to the
    /// bit, what the lanes compute on processors without SSE.
    #[test]
    fn single_precision_weights_match_the_double_ones() {
        let re: Real = 0.031;
        let w = NumberDensityWeight { re };
        // The definition, in a form without cancellation near `re` (where `re/r +
        // r/re − 2` in double precision keeps only a few digits of a tiny weight).
        let exact = |r: Real| (re - r) * (re - r) / (re * r);
        let distances: Vec<Real> = (1..=200)
            .map(|k| re * k as Real / 201.0)
            .chain([re * (1.0 - 1e-4), re * (1.0 - 1e-7), 1e-6 * re])
            .collect();
        for len in [1, 3, 4, 7, distances.len()] {
            let r = &distances[distances.len() - len..];
            let mut block: Vec<Real> = r.iter().map(|r| r * r).collect();
            w.single_precision_weights_of_squared(&mut block);
            for (&r, &got) in r.iter().zip(&block) {
                let expected = exact(r);
                assert!(
                    (got - expected).abs() <= PAIR_WEIGHT_TOLERANCE * expected,
                    "w({r}): {got} against {expected}"
                );
                if r < 0.9 * re {
                    assert!((got - w.weight(r)).abs() <= PAIR_WEIGHT_TOLERANCE * w.weight(r));
                }
                // The same operations on single `f32`s, in the same order.
                let (r2, deficit, re32) = ((r * r) as f32, (re * re - r * r) as f32, re as f32);
                let root = r2.sqrt();
                let sum = re32 + root;
                assert_eq!(
                    got,
                    Real::from(deficit * deficit / (sum * sum * (re32 * root)))
                );
            }
        }
    }

    /// The double-precision forms from `r²` are the definitions to the bit: the root
    /// of a correctly rounded square is the number squared.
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
