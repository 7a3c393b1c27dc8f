//! Fluid velocity at a grain, eqs. 19–21:
//!
//! - eq. 19: `u_f,i = Σ_fluid u_j ws(|r_j − r_i|) / Σ_fluid ws(|r_j − r_i|)`;
//! - eq. 20, corrected (physics.md): `ws(r) = 1 − 5x⁴ + 4x⁵`, `x = r/re`;
//! - eq. 21: near the bed only fluid particles above it enter the average, which
//!   overestimates the flow at the grain; the bed-tangential part is scaled by the
//!   fluid fraction of the grain's neighbourhood `n_s/ns0` (`n_s` over fluid neighbours
//!   with the weight of eq. 5, capped at 1) and the bed-normal part is kept.
//!
//! The bed normal at a grain is taken as the direction towards its fluid neighbours,
//! `Σ_fluid (r_j − r_i) w(r)`; where the fluid surrounds the grain evenly (a grain in
//! suspension) that sum is small against `re Σ w` and no bed side is defined: no
//! correction then, and lift has no direction.

use rayon::prelude::*;

use crate::dem::NO_SLOT;
use crate::kernels::{NumberDensityWeight, SmoothWeight, Weight};
use crate::neighbors::CellGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

/// Below this one-sidedness `|Σ (r_j − r_i) w| / (re Σ w)` the fluid surrounds a grain
/// and no bed side is defined.
pub const ONE_SIDED_THRESHOLD: Real = 0.1;

/// The fluid around one grain.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocalFluid {
    /// Eq. 19 (m/s).
    pub velocity: Vector,
    /// `Σ ws`: zero when no fluid particle is within reach.
    pub velocity_weight_sum: Real,
    /// `n_s`: fluid number density around the grain (eq. 5 weight).
    pub fluid_number_density: Real,
    /// Unit vector from the bed towards the fluid, where the neighbourhood is
    /// one-sided.
    pub away_from_bed: Option<Vector>,
}

/// Samples the fluid around every grain (in gather form).
pub fn sample_local_fluid(
    grid: &CellGrid,
    particles: &ParticleBuffers,
    slot_of_grain: &[u32],
    velocity_weight: SmoothWeight,
    density_weight: NumberDensityWeight,
    out: &mut [LocalFluid],
) {
    let radius = velocity_weight.re.max(density_weight.re);
    out.par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .zip(slot_of_grain.par_iter())
        .for_each(|(sample, &slot)| {
            *sample = LocalFluid::default();
            if slot == NO_SLOT {
                return;
            }
            let (mut weighted, mut ws_sum, mut n, mut toward) =
                (Vector::ZERO, 0.0, 0.0, Vector::ZERO);
            grid.for_each_neighbor_among(
                &particles.position,
                slot as usize,
                radius,
                |j| particles.role[j] == FluidRole::Fluid,
                |j, offset, r| {
                    if r < velocity_weight.re {
                        let ws = velocity_weight.weight(r);
                        weighted += particles.velocity[j] * ws;
                        ws_sum += ws;
                    }
                    if r < density_weight.re {
                        let w = density_weight.weight(r);
                        n += w;
                        toward += offset * w;
                    }
                },
            );
            if ws_sum > 0.0 {
                sample.velocity = weighted / ws_sum;
            }
            sample.velocity_weight_sum = ws_sum;
            sample.fluid_number_density = n;
            if n > 0.0 && toward.length() > ONE_SIDED_THRESHOLD * density_weight.re * n {
                sample.away_from_bed = Some(toward.normalize());
            }
        });
}

/// Eq. 21: the bed-tangential part of the sampled velocity scaled by
/// `min(1, n_s/ns0)`, the bed-normal part kept.
pub fn near_bed_velocity(sample: &LocalFluid, packed_number_density: Real) -> Vector {
    let Some(normal) = sample.away_from_bed else {
        return sample.velocity;
    };
    let normal_part = normal * sample.velocity.dot(normal);
    let tangential = sample.velocity - normal_part;
    let fraction = (sample.fluid_number_density / packed_number_density).min(1.0);
    tangential * fraction + normal_part
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_bed_correction_scales_only_the_tangential_part() {
        let sample = LocalFluid {
            velocity: Vector::new(0.4, -0.1),
            velocity_weight_sum: 1.0,
            fluid_number_density: 1.0,
            away_from_bed: Some(Vector::Y),
        };
        let corrected = near_bed_velocity(&sample, 4.0);
        assert!((corrected - Vector::new(0.1, -0.1)).length() < 1e-15);
        // In suspension (no bed side) the velocity is left alone.
        let free = LocalFluid {
            away_from_bed: None,
            ..sample
        };
        assert_eq!(near_bed_velocity(&free, 4.0), free.velocity);
    }
}
