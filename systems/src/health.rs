//! Detection of a run that has gone numerically wrong.
//!
//! The step stops at the first sign: a diagnosis names the criterion, the particle and
//! where it was, and the engine finishes every output up to that point.

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::particles::ParticleBuffers;

/// What went wrong, where, and when.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnosis {
    /// The criterion that failed (e.g. `non_finite_state`).
    pub criterion: String,
    /// Step at which it failed.
    pub step: u64,
    /// Simulated time at the end of that step (s).
    pub time_s: f64,
    /// Id of the offending particle.
    pub particle_id: u32,
    /// Its phase.
    pub phase: Phase,
    /// Its position (m), as far as it is known.
    pub position_m: [f64; 2],
    /// A sentence for the terminal.
    pub detail: String,
}

/// Set by a check system; the run loop stops when it is `Some`.
#[derive(Resource, Clone, Debug, Default)]
pub struct Instability(pub Option<Diagnosis>);

/// System: stops the run at the first particle with a non-finite position or velocity
/// (the lowest slot, which is deterministic).
pub fn check_finite_state(
    particles: Res<ParticleBuffers>,
    clock: Res<StepClock>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() {
        return;
    }
    let bad = (0..particles.len())
        .find(|&i| !(particles.position[i].is_finite() && particles.velocity[i].is_finite()));
    if let Some(i) = bad {
        let x = particles.position[i];
        instability.0 = Some(Diagnosis {
            criterion: "non_finite_state".into(),
            step: clock.step + 1,
            time_s: clock.time_s + clock.dt_s,
            particle_id: particles.id[i],
            phase: particles.phase[i],
            position_m: [x.x, x.y],
            detail: format!(
                "position {:?} m, velocity {:?} m/s",
                x, particles.velocity[i]
            ),
        });
    }
}

/// Bounds checked by the stability monitor.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct StabilityLimits {
    /// Largest particle Courant number `|u| Δt / l0`.
    pub max_particle_courant: f64,
    /// Largest speed (m/s): a runaway particle.
    pub max_speed: f64,
    /// Particle spacing `l0` (m).
    pub spacing: f64,
}

/// System, stability monitor: stops the run at the fastest particle when it breaks the
/// particle Courant bound or runs away (only fluid and grains move).
pub fn check_speed_bounds(
    particles: Res<ParticleBuffers>,
    clock: Res<StepClock>,
    limits: Res<StabilityLimits>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() {
        return;
    }
    let speed2 = |i: usize| match particles.phase[i] {
        Phase::Fluid | Phase::Solid => particles.velocity[i].length_squared(),
        Phase::Wall | Phase::DummyWall => 0.0,
    };
    let Some((i, s2)) = crate::parallel::arg_max(particles.len(), speed2) else {
        return;
    };
    let speed = s2.sqrt();
    let courant = speed * clock.dt_s / limits.spacing;
    let criterion = if speed > limits.max_speed {
        Some((
            "runaway_speed",
            format!("speed {speed:.4e} m/s exceeds {} m/s", limits.max_speed),
        ))
    } else if courant > limits.max_particle_courant {
        Some((
            "courant_bound",
            format!(
                "particle Courant number |u|·dt/l0 = {courant:.3} exceeds {}",
                limits.max_particle_courant
            ),
        ))
    } else {
        None
    };
    if let Some((criterion, detail)) = criterion {
        let x = particles.position[i];
        instability.0 = Some(Diagnosis {
            criterion: criterion.into(),
            step: clock.step + 1,
            time_s: clock.time_s + clock.dt_s,
            particle_id: particles.id[i],
            phase: particles.phase[i],
            position_m: [x.x, x.y],
            detail,
        });
    }
}
