//! The E-MPS predictor–corrector step (Oochi et al. 2010), on eq. 2:
//!
//! 1. predictor: `u* = uⁿ + Δt (ν∇²uⁿ + g)`, `r* = rⁿ + Δt u*`;
//! 2. number density and pressure at `r*` (eqs. 8–9);
//! 3. corrector: `uⁿ⁺¹ = u* − Δt/ρ0 ⟨∇P⟩*`, `rⁿ⁺¹ = r* + Δt (uⁿ⁺¹ − u*)`.
//!
//! Only fluid particles move here; sand has its own integrator.

use rayon::prelude::*;

use crate::parallel::SCAN_CHUNK;
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Step 1: applies the explicit acceleration (m/s²) over `dt` (s) to the fluid.
pub fn predict(
    role: &[FluidRole],
    acceleration: &[Vector],
    dt: Real,
    velocity: &mut [Vector],
    position: &mut [Vector],
) {
    velocity
        .par_iter_mut()
        .zip(position.par_iter_mut())
        .with_min_len(SCAN_CHUNK)
        .enumerate()
        .for_each(|(i, (u, r))| {
            if role[i] == FluidRole::Fluid {
                *u += acceleration[i] * dt;
                *r += *u * dt;
            }
        });
}

/// Step 3: applies the pressure acceleration `−∇P/ρ0` (m/s²) over `dt` (s): the
/// velocity changes by `Δu = −Δt ∇P/ρ0` and the position by `Δt Δu`.
pub fn correct(
    pressure_acceleration: &[Vector],
    dt: Real,
    velocity: &mut [Vector],
    position: &mut [Vector],
) {
    velocity
        .par_iter_mut()
        .zip(position.par_iter_mut())
        .zip(pressure_acceleration.par_iter())
        .with_min_len(SCAN_CHUNK)
        .for_each(|((u, r), a)| {
            let du = *a * dt;
            *u += du;
            *r += du * dt;
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_fall_follows_symplectic_euler() {
        let g = Vector::new(0.0, -9.81);
        let dt = 1e-3;
        let mut u = vec![Vector::ZERO];
        let mut r = vec![Vector::ZERO];
        for _ in 0..1000 {
            predict(&[FluidRole::Fluid], &[g], dt, &mut u, &mut r);
            correct(&[Vector::ZERO], dt, &mut u, &mut r);
        }
        // After n steps: u = n g dt, r = g dt² n(n+1)/2.
        assert!((u[0].y + 9.81).abs() < 1e-9);
        assert!((r[0].y + 9.81 * 1e-6 * 1000.0 * 1001.0 / 2.0).abs() < 1e-9);
        // Walls do not move.
        let mut u = vec![Vector::ZERO];
        let mut r = vec![Vector::ONE];
        predict(&[FluidRole::Wall], &[g], dt, &mut u, &mut r);
        assert_eq!(r[0], Vector::ONE);
    }
}
