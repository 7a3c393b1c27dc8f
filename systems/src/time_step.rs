//! Adaptive time step (effect `adaptive_time_step`): the largest `Δt` that every
//! stability bound of the explicit scheme allows, chosen after each step for the next:
//!
//! ```text
//! Δt = min( C_a l0 / (c + |u|max),     acoustic Courant bound of the E-MPS pressure (eq. 9)
//!           C_u l0 / |u|max,           particle Courant bound
//!           D l0² / ν,                 viscous diffusion bound (eq. 12)
//!           n_sub t_c / N_c,           DEM: N_c sub-steps per contact duration t_c
//!           Δt_max )                   the scene's time step
//! ```
//!
//! Below a floor `Δt_min` the run stops with a diagnosis (`time_step_floor`) rather
//! than crawl.

use bevy_ecs::prelude::*;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::health::{Instability, diagnose};
use crate::parallel::arg_max;
use crate::particles::ParticleBuffers;
use crate::real::Real;

/// The bounds' constants.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct TimeStepBounds {
    /// Particle spacing `l0` (m).
    pub spacing: Real,
    /// Sound speed `c` (m/s).
    pub sound_speed: Real,
    /// Kinematic viscosity `ν` (m²/s).
    pub kinematic_viscosity: Real,
    /// Acoustic Courant number `C_a`.
    pub acoustic_courant: Real,
    /// Particle Courant number `C_u`.
    pub particle_courant: Real,
    /// Diffusion number `D`.
    pub diffusion_number: Real,
    /// DEM bound `n_sub t_c / N_c` (s); infinite without sand.
    pub dem_limit: Real,
    /// Largest step, the scene's (s).
    pub max_time_step: Real,
    /// Smallest step before the run stops (s).
    pub min_time_step: Real,
}

/// The step to take next (read by the engine before each step).
#[derive(Resource, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimeStepControl {
    /// Length of the next step (s).
    pub next_dt: Real,
}

/// The largest stable step (s) for the largest speed `max_speed` (m/s), and the name
/// of the bound that sets it.
pub fn stable_time_step(bounds: &TimeStepBounds, max_speed: Real) -> (Real, &'static str) {
    let l0 = bounds.spacing;
    let candidates = [
        (
            bounds.acoustic_courant * l0 / (bounds.sound_speed + max_speed),
            "acoustic Courant",
        ),
        (
            bounds.particle_courant * l0 / max_speed.max(1e-300),
            "particle Courant",
        ),
        (
            bounds.diffusion_number * l0 * l0 / bounds.kinematic_viscosity.max(1e-300),
            "viscous diffusion",
        ),
        (bounds.dem_limit, "DEM contact"),
        (bounds.max_time_step, "scene time step"),
    ];
    candidates.into_iter().fold(
        (Real::INFINITY, ""),
        |best, c| if c.0 < best.0 { c } else { best },
    )
}

/// System, last of the check stage: chooses the next step from the fastest water
/// particle or grain, or stops the run when it falls below the floor.
pub fn choose_time_step(
    particles: Res<ParticleBuffers>,
    bounds: Res<TimeStepBounds>,
    clock: Res<StepClock>,
    mut control: ResMut<TimeStepControl>,
    mut instability: ResMut<Instability>,
) {
    let speed2 = |i: usize| match particles.phase[i] {
        Phase::Fluid | Phase::Solid => particles.velocity[i].length_squared(),
        Phase::Wall | Phase::DummyWall => 0.0,
    };
    let fastest = arg_max(particles.len(), speed2);
    let speed = fastest.map_or(0.0, |(_, s2)| s2.sqrt());
    let (dt, bound) = stable_time_step(&bounds, speed);
    if dt < bounds.min_time_step && instability.0.is_none() {
        let i = fastest.map_or(0, |(i, _)| i);
        let detail = format!(
            "the {bound} bound asks for Δt = {dt:.3e} s (|u| = {speed:.3e} m/s), below the floor {:.3e} s",
            bounds.min_time_step
        );
        instability.0 = Some(diagnose(&particles, &clock, i, "time_step_floor", detail));
    }
    control.next_dt = dt.max(bounds.min_time_step);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds() -> TimeStepBounds {
        TimeStepBounds {
            spacing: 0.005,
            sound_speed: 15.0,
            kinematic_viscosity: 1e-6,
            acoustic_courant: 0.2,
            particle_courant: 0.25,
            diffusion_number: 0.2,
            dem_limit: Real::INFINITY,
            max_time_step: 1e-4,
            min_time_step: 1e-7,
        }
    }

    #[test]
    fn each_bound_takes_over_in_its_regime() {
        let b = bounds();
        // At rest the acoustic bound 0.2 · 0.005 / 15 = 6.67e-5 s is below the cap.
        let (dt, bound) = stable_time_step(&b, 0.0);
        assert!((dt - 0.2 * 0.005 / 15.0).abs() < 1e-18 && bound == "acoustic Courant");
        // A fast particle: 0.25 · 0.005 / 30 beats 0.2 · 0.005 / 45.
        let (dt, bound) = stable_time_step(&b, 30.0);
        assert!((dt - 0.2 * 0.005 / 45.0).abs() < 1e-18, "{dt} {bound}");
        // The particle bound binds only where C_u (c + u) < C_a u.
        let strict = TimeStepBounds {
            particle_courant: 0.1,
            ..b
        };
        let (dt, bound) = stable_time_step(&strict, 100.0);
        assert!((dt - 0.1 * 0.005 / 100.0).abs() < 1e-18 && bound == "particle Courant");
        let viscous = TimeStepBounds {
            kinematic_viscosity: 1.0,
            ..b
        };
        assert_eq!(stable_time_step(&viscous, 0.0).1, "viscous diffusion");
        let dem = TimeStepBounds {
            dem_limit: 1e-6,
            ..b
        };
        assert_eq!(stable_time_step(&dem, 0.0), (1e-6, "DEM contact"));
        let capped = TimeStepBounds {
            max_time_step: 1e-6,
            ..b
        };
        assert_eq!(stable_time_step(&capped, 0.0), (1e-6, "scene time step"));
    }
}
