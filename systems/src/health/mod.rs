//! Detection of a run that has gone numerically wrong.
//!
//! The step stops at the first sign: a diagnosis names the criterion, the particle and
//! where it was, and the engine finishes every output up to that point.
//!
//! | criterion | failed when | system |
//! |---|---|---|
//! | `non_finite_state` | a position or velocity is not finite | [`check_finite_state`] (core) |
//! | `runaway_speed` | `|u| > f_u c` | [`check_speed_bounds`] |
//! | `courant_bound` | `|u| Δt / l0 > C_max` | [`check_speed_bounds`] |
//! | `wall_penetration` | a water particle or grain centre lies deeper than `f_w l0` behind a wall line (within the wall's particle band) | [`check_particle_placement`] |
//! | `clustering` | two particles seen by the water (fluid with fluid, wall or dummy) closer than `f_c l0` | [`check_particle_placement`] |
//! | `left_periodic_domain` | with `periodic_x`, a water particle or grain leaves the domain through its top or bottom | [`check_periodic_domain_kept`] |
//!
//! The finite-state and speed checks live here; the placement checks (walls and
//! clustering), with the wall band that confines them, in `placement.rs`.

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::boundaries::domain::DomainExits;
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
    let is_bad =
        |i: usize| !(particles.position[i].is_finite() & particles.velocity[i].is_finite());
    // Nothing is wrong at almost every step: a parallel test first, the lowest bad
    // slot (which is deterministic) only when there is one.
    if !crate::parallel::any_particle(particles.len(), is_bad) {
        return;
    }
    if let Some(i) = (0..particles.len()).find(|&i| is_bad(i)) {
        let detail = format!(
            "position {:?} m, velocity {:?} m/s",
            particles.position[i], particles.velocity[i]
        );
        instability.0 = Some(diagnose(&particles, &clock, i, "non_finite_state", detail));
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
    /// Deepest a water particle or grain centre may lie behind a wall line (m).
    pub max_wall_penetration: f64,
    /// Thickness of the walls' particle band (m): deeper points are beyond the wall,
    /// not in it.
    pub wall_thickness: f64,
    /// Closest two particles seen by the water may come (m).
    pub min_pair_distance: f64,
}

/// The diagnosis of particle slot `i` at the end of the current step.
pub fn diagnose(
    particles: &ParticleBuffers,
    clock: &StepClock,
    i: usize,
    criterion: &str,
    detail: String,
) -> Diagnosis {
    let x = particles.position[i];
    Diagnosis {
        criterion: criterion.into(),
        step: clock.step + 1,
        time_s: clock.time_s + clock.dt_s,
        particle_id: particles.id[i],
        phase: particles.phase[i],
        position_m: [x.x, x.y],
        detail,
    }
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
    // Nothing is too fast at almost every step: a test of every particle against the
    // smaller bound first, which vectorises where the search for the fastest does
    // not; the search only when it fails. Just under the bound, so that its rounding
    // can only send a particle to the search, never spare one the criteria. (A NaN
    // speed never gets here: the finiteness check runs first and stops the run.)
    let bound = limits
        .max_speed
        .min(limits.max_particle_courant * limits.spacing / clock.dt_s);
    let screen = bound * bound * (1.0 - 1e-9);
    if !crate::parallel::any_particle(particles.len(), |i| speed2(i) > screen) {
        return;
    }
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
        instability.0 = Some(diagnose(&particles, &clock, i, criterion, detail));
    }
}

/// System, stability monitor: stops a periodic run at the first water particle or
/// grain (the lowest slot) that leaves the domain through its top or bottom, before
/// the domain's edge removes it. A periodic domain has no ends: nothing may leave it,
/// and what does is water thrown out by an unstable flow (or a domain cut too low
/// over a physical splash), which would silently take its mass and momentum out of
/// the channel's balance. Outside a periodic domain what leaves is counted, not
/// stopped ([`crate::boundaries::domain::remove_escaped_particles`]).
pub fn check_periodic_domain_kept(
    particles: Res<ParticleBuffers>,
    exits: Res<DomainExits>,
    clock: Res<StepClock>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() || !exits.periodic_x {
        return;
    }
    let left = |i: usize| {
        matches!(particles.phase[i], Phase::Fluid | Phase::Solid)
            & exits.is_outside(particles.position[i])
    };
    if !crate::parallel::any_particle(particles.len(), left) {
        return;
    }
    if let Some(i) = (0..particles.len()).find(|&i| left(i)) {
        let x = particles.position[i];
        let detail = format!(
            "it left the periodic domain at y = {:.6} m (the domain spans y {} to {} m) at ({:.3}, {:.3}) m/s: a periodic channel keeps its water and sand",
            x.y, exits.min.y, exits.max.y, particles.velocity[i].x, particles.velocity[i].y
        );
        instability.0 = Some(diagnose(
            &particles,
            &clock,
            i,
            "left_periodic_domain",
            detail,
        ));
    }
}

mod placement;

pub use placement::{
    BUILDS_BEFORE_RETRY, BandCandidates, PlacementMargins, WallBand, WallLines,
    check_particle_placement, closest_fluid_pair, closest_measured_pair, deepest_wall_penetration,
    deepest_wall_penetration_among,
};

#[cfg(test)]
mod tests;
