//! The near-bed turbulent fluctuation of the bed forcing: the flow's bursts, which
//! the E-MPS water at the grain's scale does not resolve, as a random modulation of
//! the mean bed forcing of each bed-bound grain.
//!
//! A grain of the bed surface sees the fluid velocity `u_f = ū (1 + σ ξ(t))`: its
//! mean `ū` at the grain and a fluctuation of relative intensity `σ = u'_rms / ū`.
//! Its drag goes with `u_f |u_f|`, so that over the fluctuation the force on it is
//! its mean times `(1 + σ ξ)|1 + σ ξ| / E[(1 + σ ξ)|1 + σ ξ|]`. The mean is the flow's
//! mean shear on the grain: `F̃`, the mean bed forcing ([`super::wall_reaction`],
//! which adds up to the bed shear) averaged over a time `T_m` that the grain-scale
//! noise of the E-MPS reaction averages out in (under still water it does, and `F̃`
//! falls to nothing; the reaction's own noise stays in the forcing `F̄` as before).
//! The grain takes
//!
//! ```text
//! F = F̄ + F̃ [(1 + σ ξ)|1 + σ ξ| / E[(1 + σ ξ)|1 + σ ξ|] − 1]                 (1)
//! F̃ ← F̃ + (F̄ − F̃) min(1, Δt/T_m),   zero off the bed
//! ```
//!
//! (`E[…]` is `1 + σ²` but for the tail where the fluctuation reverses the flow:
//! [`mean_drag_factor`]). The bracket has a mean of nothing whatever `σ`, so the
//! bed's total stays the bed shear on the mean.
//!
//! **Intensity.** Nezu & Nakagawa (1993, *Turbulence in open-channel flows*, their
//! semi-empirical law of the intensities) fit `u'_rms / u* = D_u exp(−y/h)` with
//! `D_u = 2.30` over the depth of open-channel flows, rough beds included; near the
//! bed (`y ≪ h`) it is `2.30 u*`.
//! The mean velocity at a grain's centre, `y = d/2` above the log law's origin, is
//! `ū/u* = (1/κ) ln(30 y / k_s)` (κ = 0.41, `k_s` = 2.5 d: 4.37), so that
//! `σ = 2.30 / 4.37 = 0.53` ([`nezu_nakagawa_intensity`]) whatever the grain and the
//! flow.
//!
//! **Time.** `ξ` is an Ornstein–Uhlenbeck process of unit variance and correlation
//! time `T` for each grain, the Langevin model of a velocity seen by a particle:
//!
//! ```text
//! ξ(t + Δt) = a ξ(t) + √(1 − a²) η,   a = exp(−Δt/T),   η ~ N(0, 1)           (2)
//! ```
//!
//! exact for any `Δt` (its variance stays 1). Nezu & Nakagawa's integral length
//! scale near the bed, `L_x ≈ √(y h)`, over the mean velocity there gives `T` ≈ 0.02
//! s for 5 mm grains under a few centimetres of water (`L_x` ≈ 11 mm, `ū` ≈ 0.6 m/s
//! at S = 0.04 in `scenes/bedload.ron`). The grains' processes are independent: an
//! eddy near the bed is about two grains long, a coarse model of its extent.
//!
//! `η` comes from a counter-based generator (the seed, the grain's index and the
//! step), so the draws do not depend on the thread count or on the order of the
//! grains, and a resumed run draws what an uninterrupted one would.

use rayon::prelude::*;

use crate::real::{Real, Vector};

/// Von Kármán's constant of the log law.
pub const KARMAN: Real = 0.41;
/// Nezu & Nakagawa's (1993) constant of the streamwise intensity,
/// `u'_rms / u* = D_u exp(−y/h)`.
pub const NEZU_D_U: Real = 2.30;

/// `σ = u'_rms / ū` at `y` above the log law's origin over a bed of roughness `k_s`
/// (`y_over_ks = y / k_s`, with `y ≪ h`): `D_u / ((1/κ) ln(30 y/k_s))`. Panics where
/// the log law's mean velocity is not positive (`y ≤ k_s/30`).
pub fn nezu_nakagawa_intensity(y_over_ks: Real) -> Real {
    let mean = (30.0 * y_over_ks).ln() / KARMAN;
    assert!(
        mean > 0.0,
        "the log law has no positive velocity at y/k_s = {y_over_ks}"
    );
    NEZU_D_U / mean
}

/// `E[x |x|]` for `x = 1 + σ ξ`, `ξ ~ N(0, 1)`: the mean drag factor of eq. 1,
/// `1 + σ²` less twice the part of `x²` where `x < 0`. By the trapezoidal rule over
/// ±12 standard deviations on 24 000 intervals (the integrand's kink at `x = 0` is
/// of second order, so it converges to round-off well before).
pub fn mean_drag_factor(sigma: Real) -> Real {
    if sigma == 0.0 {
        return 1.0;
    }
    let intervals = 24_000;
    let (lo, hi) = (-12.0, 12.0);
    let h = (hi - lo) / intervals as Real;
    let density = |z: Real| (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let integrand = |z: Real| {
        let x = 1.0 + sigma * z;
        x * x.abs() * density(z)
    };
    let inner: Real = (1..intervals).map(|k| integrand(lo + k as Real * h)).sum();
    h * (inner + 0.5 * (integrand(lo) + integrand(hi)))
}

/// The factor of eq. 1 for one `ξ`.
pub fn drag_factor(sigma: Real, xi: Real, mean: Real) -> Real {
    let x = 1.0 + sigma * xi;
    x * x.abs() / mean
}

/// A standard normal number, a pure function of `(seed, stream, index, step)`:
/// splitmix64 of the four, two uniforms, Box–Muller.
pub fn normal(seed: u64, stream: u64, index: u64, step: u64) -> Real {
    let mix = crate::random::splitmix64;
    let key = mix(mix(mix(mix(seed) ^ stream) ^ index) ^ step);
    let unit = |z: u64| ((z >> 11) as Real + 0.5) / (1u64 << 53) as Real;
    let (u1, u2) = (unit(key), unit(mix(key)));
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// The draws of the first value and of the steps: different streams.
const START: u64 = 1;
const STEP: u64 = 2;

/// The fluctuation of every grain, by grain index.
#[derive(bevy_ecs::prelude::Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct BedFluctuation {
    /// Relative intensity `σ` of the fluid velocity at a bed grain.
    pub intensity: Real,
    /// Correlation time `T` (s).
    pub correlation_time_s: Real,
    /// Seed of the draws.
    pub seed: u64,
    /// Time `T_m` (s) of the mean `F̃` that the bursts scale with.
    pub mean_time_s: Real,
    /// `E[(1 + σ ξ)|1 + σ ξ|]` ([`mean_drag_factor`]).
    pub mean_factor: Real,
    /// `ξ` of each grain.
    pub xi: Vec<Real>,
    /// `F̃` of each grain (N).
    pub mean_force: Vec<Vector>,
}

impl BedFluctuation {
    /// The process at intensity `σ` and correlation time `T`, its bursts scaled by
    /// the forcing's mean over `T_m`; no grain started.
    pub fn new(intensity: Real, correlation_time_s: Real, mean_time_s: Real, seed: u64) -> Self {
        Self {
            intensity,
            correlation_time_s,
            seed,
            mean_time_s,
            mean_factor: mean_drag_factor(intensity),
            xi: Vec::new(),
            mean_force: Vec::new(),
        }
    }

    /// Adds each bed-bound grain's burst to its force (eq. 1): `filtered` is its
    /// mean forcing `F̄` of this step (N), `bound` whether a grain is bed-bound; a
    /// grain off the bed loses its `F̃`. Call after [`Self::advance`].
    pub fn add_bursts(
        &mut self,
        force: &mut [Vector],
        filtered: &[Vector],
        bound: impl Fn(usize) -> bool + Sync,
        dt: Real,
    ) {
        self.mean_force.resize(force.len(), Vector::ZERO);
        let relax = (dt / self.mean_time_s).min(1.0);
        let (sigma, mean_factor, xi) = (self.intensity, self.mean_factor, &self.xi);
        force
            .par_iter_mut()
            .with_min_len(crate::parallel::MIN_PARTICLES_PER_TASK)
            .zip(self.mean_force.par_iter_mut())
            .zip(filtered.par_iter())
            .enumerate()
            .for_each(|(grain, ((force, mean), &filtered))| {
                if !bound(grain) {
                    *mean = Vector::ZERO;
                    return;
                }
                *mean += (filtered - *mean) * relax;
                *force += *mean * (drag_factor(sigma, xi[grain], mean_factor) - 1.0);
            });
    }

    /// Advances every grain's `ξ` by `dt` (eq. 2) at the start of step `step`; grains
    /// new to it start from a draw of the stationary law.
    pub fn advance(&mut self, grains: usize, step: u64, dt: Real) {
        let seed = self.seed;
        let started = self.xi.len().min(grains);
        self.xi.truncate(grains);
        self.xi
            .extend((started..grains).map(|grain| normal(seed, START, grain as u64, step)));
        let a = (-dt / self.correlation_time_s).exp();
        let b = (1.0 - a * a).sqrt();
        self.xi[..started]
            .par_iter_mut()
            .with_min_len(crate::parallel::MIN_PARTICLES_PER_TASK)
            .enumerate()
            .for_each(|(grain, xi)| {
                *xi = a * *xi + b * normal(seed, STEP, grain as u64, step);
            });
    }

    /// The factor of eq. 1 of grain `grain`.
    pub fn factor(&self, grain: usize) -> Real {
        drag_factor(self.intensity, self.xi[grain], self.mean_factor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intensity_at_a_grain_centre_is_nezu_over_the_log_law() {
        // y = d/2 over k_s = 2.5 d: (1/0.41) ln 6 = 4.370, so 2.30 / 4.370 = 0.5263.
        let sigma = nezu_nakagawa_intensity(0.2);
        assert!((sigma - 0.5263).abs() < 1e-4, "{sigma}");
    }

    #[test]
    fn mean_drag_factor_matches_its_closed_form() {
        // E[x|x|] for x ~ N(1, s²) is (1 + s²)(1 − 2Φ(−1/s)) + 2 s φ(1/s); at s = 0.2
        // Φ(−5) = 2.87e-7 and φ(5) = 1.487e-6, so 1.04 (1 − 5.73e-7) + 5.95e-7.
        let small = mean_drag_factor(0.2);
        let expected = 1.04 * (1.0 - 2.0 * 2.866_516e-7) + 2.0 * 0.2 * 1.486_720e-6;
        assert!(
            (small - expected).abs() < 1e-9,
            "{small} against {expected}"
        );
        // At s = 1: 2 (1 − 2Φ(−1)) + 2 φ(1) = 2 (1 − 0.317311) + 0.483941.
        let large = mean_drag_factor(1.0);
        let expected = 2.0 * (1.0 - 2.0 * 0.158_655_25) + 2.0 * 0.241_970_72;
        assert!(
            (large - expected).abs() < 1e-7,
            "{large} against {expected}"
        );
    }

    #[test]
    fn the_process_is_stationary_of_unit_variance_and_keeps_the_mean_forcing() {
        // 2000 grains for 400 steps of T/4: the variance of ξ stays 1, its lag-one
        // correlation is exp(−1/4), and the mean of the factor of eq. 1 is 1 (each
        // to the sampling error of ~8e5 correlated draws, a few 1e-3).
        let mut fluctuation = BedFluctuation::new(0.53, 0.02, 0.5, 7);
        let (grains, steps, dt) = (2000, 400, 0.005);
        let (mut sum, mut square, mut lagged, mut factor, mut count) = (0.0, 0.0, 0.0, 0.0, 0.0);
        fluctuation.advance(grains, 0, dt);
        for step in 1..=steps {
            let before = fluctuation.xi.clone();
            fluctuation.advance(grains, step, dt);
            for (grain, (&x, &x0)) in fluctuation.xi.iter().zip(&before).enumerate() {
                sum += x;
                square += x * x;
                lagged += x * x0;
                factor += fluctuation.factor(grain);
                count += 1.0;
            }
        }
        let (mean, variance) = (sum / count, square / count);
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((variance - 1.0).abs() < 0.02, "variance {variance}");
        let correlation = lagged / count;
        assert!(
            (correlation - (-0.25f64).exp()).abs() < 0.01,
            "{correlation}"
        );
        assert!(
            (factor / count - 1.0).abs() < 0.02,
            "mean factor {}",
            factor / count
        );
    }

    #[test]
    fn draws_are_a_function_of_seed_grain_and_step_only() {
        let mut one = BedFluctuation::new(0.5, 0.02, 0.5, 3);
        let mut other = BedFluctuation::new(0.5, 0.02, 0.5, 3);
        one.advance(10, 0, 1e-4);
        one.advance(10, 1, 1e-4);
        // The same grains started at once, or five then ten: the first five agree.
        other.advance(5, 0, 1e-4);
        other.advance(10, 1, 1e-4);
        assert_eq!(one.xi[..5], other.xi[..5]);
        // Another seed, grain, step or stream draws another number.
        let base = normal(3, STEP, 0, 1);
        for other in [
            normal(4, STEP, 0, 1),
            normal(3, STEP, 1, 1),
            normal(3, STEP, 0, 2),
            normal(3, START, 0, 1),
        ] {
            assert_ne!(base, other);
        }
    }

    #[test]
    fn bursts_scale_with_the_mean_forcing_and_spare_grains_off_the_bed() {
        // Grain 0 bound under a steady forcing of 1 N along x, grain 1 off the bed:
        // after 10 T_m its F̃ is the forcing to e^-10, its force the forcing times
        // the factor of its ξ; grain 1 keeps its force untouched.
        let mut fluctuation = BedFluctuation::new(0.5, 0.02, 0.05, 11);
        let filtered = [Vector::new(1.0, 0.0), Vector::new(3.0, 0.0)];
        let mut force = filtered;
        for step in 0..10_000 {
            fluctuation.advance(2, step, 5e-5);
            force = filtered;
            fluctuation.add_bursts(&mut force, &filtered, |g| g == 0, 5e-5);
        }
        let factor = fluctuation.factor(0);
        assert!((fluctuation.mean_force[0].x - 1.0).abs() < 1e-4);
        assert!(
            (force[0].x - factor).abs() < 1e-4,
            "{} against {factor}",
            force[0].x
        );
        assert_eq!(force[1], filtered[1]);
        assert_eq!(fluctuation.mean_force[1], Vector::ZERO);
        // Under a forcing whose mean is nothing (±1 N, alternating), F̃ stays within
        // Δt/T_m = 1e-4 N of nothing, and the bursts add at most that times the
        // factor's excursion (below 20 at |ξ| < 6).
        let mut still = BedFluctuation::new(0.5, 0.02, 0.5, 11);
        let mut largest: Real = 0.0;
        for step in 0..20_000u64 {
            still.advance(1, step, 5e-5);
            let noise = [Vector::new(if step % 2 == 0 { 1.0 } else { -1.0 }, 0.0)];
            let mut force = noise;
            still.add_bursts(&mut force, &noise, |_| true, 5e-5);
            if step > 100 {
                largest = largest.max((force[0] - noise[0]).length());
            }
        }
        assert!(
            largest < 1e-4 * 20.0,
            "bursts on a noise of mean zero: {largest}"
        );
    }
}
