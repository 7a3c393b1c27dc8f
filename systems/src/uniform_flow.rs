//! Uniform open-channel flow over a bed, measured: the depth, the depth-averaged
//! velocity, the bed shear from the momentum balance, the forces on the bed, the
//! transport of the grains that move, and the time-averaged velocity profile.
//!
//! In a channel periodic along x (length `L`), driven by the along-channel component
//! `g_x = g S` of gravity (slope `S = sin α`), a steady uniform flow of depth `h`
//! carries its weight's along-channel component on the bed:
//!
//! ```text
//! τ_b = ρ g_x h                       (N/m²; h = free surface − bed surface)
//! θ   = τ_b / (ρ R g d)               (Shields number; R = ρ_s/ρ − 1, |g|)
//! q_s = Σ_moving V_s u_x / (L b)      (m²/s; V_s = π d³/6, slab width b = d)
//! q*  = q_s / √(R g d³)               (Einstein's bedload number)
//! ```
//!
//! The slab width `b = d` is the 2D convention of the coupling: a grain of the
//! vertical plane stands for a row of grains one diameter deep, so the forces on the
//! bed per unit bed area are per `L d`.
//!
//! The momentum balance also gives the force that the walls (bed and floor) exert on
//! the water without a pass over the pairs: the water's internal forces cancel pair by
//! pair (eqs. 11–12 are antisymmetric, across a periodic seam as anywhere), so over an
//! interval `Δt` the walls' along-channel force per unit bed length is
//! `(M g_x Δt − ΔP_x) / (L Δt)`, `P_x` the water's momentum (kg m/s per metre of slab),
//! `M` its mass. In a steady flow it equals `τ_b`.
//!
//! Surfaces are measured in bins of one particle spacing along x: the free surface of
//! a bin is the top (`y + l0/2`) of its highest water particle, the bed surface the
//! top (`y + d/2`) of its highest bed-bound grain; each level is the mean over the
//! bins that have one.

use crate::components::Phase;
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};

/// The bins of a channel along x: `bins` bins of `width` (m) from `x_min` (m), the
/// channel's period `bins × width`; an abscissa past either end is taken at its image.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ChannelBins {
    /// Upstream end (m).
    pub x_min: Real,
    /// Bin width (m).
    pub width: Real,
    /// Number of bins.
    pub bins: usize,
}

impl ChannelBins {
    /// Length of the channel (m).
    pub fn length(&self) -> Real {
        self.width * self.bins as Real
    }

    /// The bin of abscissa `x` (m), at its image in the channel.
    #[inline]
    pub fn bin_of(&self, x: Real) -> usize {
        let k = ((x - self.x_min) / self.width).floor() as i64;
        // The channel is periodic: every abscissa has its image in a bin.
        k.rem_euclid(self.bins as i64) as usize
    }

    /// The mean over the bins of the highest `top(i)` of the particles `i` for which
    /// `counts(i)`, at `x`: a level (m), NaN where no bin has one.
    pub fn mean_top(
        &self,
        particles: &ParticleBuffers,
        counts: impl Fn(usize) -> bool,
        top: impl Fn(usize) -> Real,
    ) -> Real {
        let mut highest = vec![Real::NEG_INFINITY; self.bins];
        for i in 0..particles.len() {
            if counts(i) {
                let k = self.bin_of(particles.position[i].x);
                highest[k] = highest[k].max(top(i));
            }
        }
        let found: Vec<Real> = highest.into_iter().filter(|y| y.is_finite()).collect();
        if found.is_empty() {
            Real::NAN
        } else {
            found.iter().sum::<Real>() / found.len() as Real
        }
    }
}

/// The free surface (m): the mean over the bins of the top of their highest water
/// particle (`y + l0/2`, particles of spacing `l0`).
pub fn free_surface(particles: &ParticleBuffers, bins: &ChannelBins, l0: Real) -> Real {
    bins.mean_top(
        particles,
        |i| particles.phase[i] == Phase::Fluid,
        |i| particles.position[i].y + 0.5 * l0,
    )
}

/// The bed surface (m): the mean over the bins of the top of their highest bed-bound
/// grain (`y + d/2`).
pub fn bed_surface(particles: &ParticleBuffers, bins: &ChannelBins, diameter: Real) -> Real {
    bins.mean_top(
        particles,
        |i| particles.phase[i] == Phase::Solid && particles.bed_bound[i],
        |i| particles.position[i].y + 0.5 * diameter,
    )
}

/// The water's momentum per unit mass summed, `Σ u` (m/s), and its particle count, in
/// slot order (the buffers' cell-sorted order, the same for every thread count).
pub fn water_velocity_sum(particles: &ParticleBuffers) -> (Vector, usize) {
    let mut sum = Vector::ZERO;
    let mut count = 0;
    for i in 0..particles.len() {
        if particles.phase[i] == Phase::Fluid {
            sum += particles.velocity[i];
            count += 1;
        }
    }
    (sum, count)
}

/// Bed shear stress of a uniform flow (Pa): `ρ g_x h`.
pub fn momentum_balance_shear(density: Real, along_channel_gravity: Real, depth: Real) -> Real {
    density * along_channel_gravity * depth
}

/// The Shields number of a bed shear `tau` (Pa) on grains of diameter `d` (m) and
/// submerged specific gravity `r`, in water of `density` under gravity `g` (m/s²).
pub fn shields_number(tau: Real, density: Real, r: Real, g: Real, d: Real) -> Real {
    tau / (density * r * g * d)
}

/// Bedload flux (m²/s): `Σ (π d³/6) u_x` over the grains that are not bed-bound,
/// per `L b`, `b = d`: `Σ (π d²/6) u_x / L`.
pub fn bedload_flux(particles: &ParticleBuffers, diameter: Real, length: Real) -> Real {
    grain_flux(particles, diameter, length, false)
}

/// The same flux of the grains that are still bed-bound (m²/s): those rolling from
/// pocket to pocket without losing contact with the bed, and any creep of the bed.
/// At rest they add nothing; on the mean it is the part of the transport that the
/// release criterion does not see.
pub fn bed_bound_flux(particles: &ParticleBuffers, diameter: Real, length: Real) -> Real {
    grain_flux(particles, diameter, length, true)
}

fn grain_flux(particles: &ParticleBuffers, diameter: Real, length: Real, bound: bool) -> Real {
    let mut sum = 0.0;
    for i in 0..particles.len() {
        if particles.phase[i] == Phase::Solid && particles.bed_bound[i] == bound {
            sum += particles.velocity[i].x;
        }
    }
    std::f64::consts::PI * diameter * diameter / 6.0 * sum / length
}

/// Einstein's bedload number `q* = q_s / √(R g d³)`.
pub fn bedload_number(flux: Real, r: Real, g: Real, d: Real) -> Real {
    flux / (r * g * d * d * d).sqrt()
}

/// A time-averaged velocity profile: the along-channel velocity of the water in bins
/// of `bin` (m) of height above the bed surface, summed over samples.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VelocityProfile {
    /// Bin height (m).
    pub bin: Real,
    /// `Σ u_x` (m/s) of the samples of each bin.
    pub sums: Vec<Real>,
    /// Particle samples of each bin.
    pub samples: Vec<u64>,
}

impl VelocityProfile {
    /// An empty profile of bins `bin` (m) high.
    pub fn new(bin: Real) -> Self {
        Self {
            bin,
            sums: Vec::new(),
            samples: Vec::new(),
        }
    }

    /// Adds every water particle above `bed` (m) to its bin.
    pub fn add(&mut self, particles: &ParticleBuffers, bed: Real) {
        if !bed.is_finite() {
            return;
        }
        for i in 0..particles.len() {
            let above = particles.position[i].y - bed;
            if particles.phase[i] != Phase::Fluid || above < 0.0 || !above.is_finite() {
                continue;
            }
            let k = (above / self.bin) as usize;
            if k >= self.sums.len() {
                self.sums.resize(k + 1, 0.0);
                self.samples.resize(k + 1, 0);
            }
            self.sums[k] += particles.velocity[i].x;
            self.samples[k] += 1;
        }
    }

    /// The bins that have samples: (centre height above the bed (m), mean `u_x`
    /// (m/s), samples).
    pub fn rows(&self) -> impl Iterator<Item = (Real, Real, u64)> + '_ {
        self.sums
            .iter()
            .zip(&self.samples)
            .enumerate()
            .filter(|(_, (_, n))| **n > 0)
            .map(|(k, (sum, &n))| ((k as Real + 0.5) * self.bin, sum / n as Real, n))
    }
}

/// The rough-wall log law `u/u* = (1/κ) ln(30 y / k_s)` (m/s) at height `y` (m).
pub fn log_law_velocity(shear_velocity: Real, y: Real, roughness: Real, kappa: Real) -> Real {
    shear_velocity / kappa * (30.0 * y / roughness).ln()
}

/// Keulegan's (1938) resistance law for rough channels: the depth-averaged velocity
/// (m/s), `U/u* = 6.25 + 5.75 log10(h/k_s)`.
pub fn keulegan_velocity(shear_velocity: Real, depth: Real, roughness: Real) -> Real {
    shear_velocity * (6.25 + 5.75 * (depth / roughness).log10())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn particles(items: &[(Phase, Vector, Vector, bool)]) -> ParticleBuffers {
        let mut p = ParticleBuffers::default();
        p.resize(items.len());
        for (k, &(phase, x, u, bed)) in items.iter().enumerate() {
            p.phase[k] = phase;
            p.position[k] = x;
            p.velocity[k] = u;
            p.bed_bound[k] = bed;
        }
        p
    }

    #[test]
    fn levels_are_the_mean_of_the_bins_highest_tops_at_their_images() {
        let bins = ChannelBins {
            x_min: 0.0,
            width: 0.01,
            bins: 4,
        };
        let (f, s) = (Phase::Fluid, Phase::Solid);
        let z = Vector::ZERO;
        let p = particles(&[
            (f, Vector::new(0.005, 0.10), z, false),
            (f, Vector::new(0.006, 0.08), z, false),
            // Past the downstream end: bin 0's image, not the highest there.
            (f, Vector::new(0.041, 0.09), z, false),
            (f, Vector::new(0.015, 0.12), z, false),
            (s, Vector::new(0.025, 0.01), z, true),
            (s, Vector::new(-0.005, 0.02), z, true),
            // A moving grain is no part of the bed.
            (s, Vector::new(0.025, 0.05), z, false),
        ]);
        let l0 = 0.01;
        assert!((free_surface(&p, &bins, l0) - (0.105 + 0.125) / 2.0).abs() < 1e-15);
        assert!((bed_surface(&p, &bins, 0.005) - (0.0125 + 0.0225) / 2.0).abs() < 1e-15);
        assert_eq!(bins.bin_of(-0.005), 3);
        assert_eq!(bins.bin_of(0.041), 0);
    }

    #[test]
    fn the_bedload_number_counts_the_moving_grains_per_slab() {
        let d = 0.005;
        let (s, z) = (Phase::Solid, Vector::ZERO);
        let p = particles(&[
            (s, z, Vector::new(0.2, 0.0), false),
            (s, z, Vector::new(0.1, 0.3), false),
            (s, z, Vector::new(5.0, 0.0), true),
        ]);
        let q = bedload_flux(&p, d, 0.5);
        // Two grains of π d³/6 at 0.3 m/s summed, over 0.5 m × d.
        let expected = std::f64::consts::PI * d.powi(3) / 6.0 * 0.3 / (0.5 * d);
        assert!((q / expected - 1.0).abs() < 1e-14);
        // The bed-bound one at 5 m/s alone in the other flux.
        let bound = bed_bound_flux(&p, d, 0.5);
        assert!((bound / (expected * 5.0 / 0.3) - 1.0).abs() < 1e-14);
        let q_star = bedload_number(q, 0.25, 9.81, d);
        assert!((q_star - expected / (0.25 * 9.81 * d.powi(3)).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn the_laws_give_their_textbook_values() {
        // θ = τ / (ρ R g d): 1 Pa on 5 mm grains of R = 0.25 is 0.0815.
        assert!((shields_number(1.0, 1000.0, 0.25, 9.81, 0.005) - 0.081_549).abs() < 1e-6);
        // At y = k_s/30 the log law is zero; at h = k_s Keulegan gives 6.25 u*.
        assert!(log_law_velocity(0.05, 0.01 / 30.0, 0.01, 0.41).abs() < 1e-15);
        assert!((keulegan_velocity(0.05, 0.01, 0.01) - 0.3125).abs() < 1e-15);
        // The profile's depth average over a log law: Keulegan's 6.25 is the integral
        // of (1/κ) ln(30 y/k_s) from y0 = k_s/30 to h, divided by h, at κ = 0.4, for
        // h ≫ k_s: (1/κ)(ln(30 h/k_s) − 1) = 2.5 ln(h/k_s) + 2.5 (ln 30 − 1).
        let depth_averaged = 2.5 * (30f64.ln() - 1.0);
        assert!((depth_averaged - 6.0).abs() < 0.05, "{depth_averaged}");
        assert!((momentum_balance_shear(1000.0, 0.0981, 0.05) - 4.905).abs() < 1e-12);
    }

    #[test]
    fn the_profile_averages_each_bin_above_the_bed() {
        let f = Phase::Fluid;
        let p = particles(&[
            (f, Vector::new(0.0, 0.012), Vector::new(0.2, 0.0), false),
            (f, Vector::new(0.0, 0.014), Vector::new(0.4, 0.0), false),
            (f, Vector::new(0.0, 0.031), Vector::new(0.6, 0.0), false),
            (f, Vector::new(0.0, 0.005), Vector::new(9.0, 0.0), false),
        ]);
        let mut profile = VelocityProfile::new(0.01);
        profile.add(&p, 0.01);
        profile.add(&p, 0.01);
        let rows: Vec<_> = profile.rows().collect();
        assert_eq!(rows.len(), 2, "below the bed and empty bins are left out");
        assert!((rows[0].0 - 0.005).abs() < 1e-15 && (rows[0].1 - 0.3).abs() < 1e-15);
        assert_eq!(rows[0].2, 4);
        assert!((rows[1].0 - 0.025).abs() < 1e-15 && (rows[1].1 - 0.6).abs() < 1e-15);
    }
}
