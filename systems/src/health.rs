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

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::geometry::signed_distance_to_polyline;
use crate::neighbors::{CellGrid, NeighborGrid, refresh_neighbor_grid};
use crate::parallel::arg_max;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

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

/// The wall polylines (solid on the right) that particles must stay out of.
#[derive(Resource, Clone, Debug, Default)]
pub struct WallLines(pub Vec<Vec<Vector>>);

/// How close the state came to the placement criteria at the last check.
#[derive(Resource, Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlacementMargins {
    /// Depth of the deepest particle behind a wall line (m; 0 when none).
    pub max_wall_penetration: Real,
    /// Distance of the closest pair seen by the water within the search radius (m;
    /// the radius when none is closer).
    pub min_pair_distance: Real,
}

/// Slot and depth (m) of the particle (fluid or grain) deepest behind a wall line,
/// counting depths up to `band` only; `None` when no particle is behind any.
pub fn deepest_wall_penetration(
    position: &[Vector],
    phase: &[Phase],
    walls: &[Vec<Vector>],
    band: Real,
) -> Option<(usize, Real)> {
    let depth = |i: usize| {
        if !matches!(phase[i], Phase::Fluid | Phase::Solid) {
            return 0.0;
        }
        walls
            .iter()
            .map(|wall| -signed_distance_to_polyline(wall, position[i]))
            .filter(|&d| d <= band)
            .fold(0.0, Real::max)
    };
    arg_max(position.len(), depth).filter(|&(_, d)| d > 0.0)
}

/// Slot of the fluid particle with the closest neighbour seen by the water (fluid,
/// wall or dummy, at full wall presence) within `radius` (m), and that distance;
/// `None` when no pair is closer than `radius`.
pub fn closest_fluid_pair(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    wall_presence: &[Real],
    radius: Real,
) -> Option<(usize, Real)> {
    let closeness = |i: usize| {
        let mut nearest = radius;
        if role[i] == FluidRole::Fluid {
            grid.for_each_neighbor(position, i, radius, |j, _, r| {
                // A re-deposited grain still growing into the bed is not yet a
                // wall: the water it displaces is moving aside.
                if role[j] != FluidRole::Ignored && wall_presence[j] == 1.0 {
                    nearest = nearest.min(r);
                }
            });
        }
        radius - nearest
    };
    arg_max(position.len(), closeness)
        .filter(|&(_, closeness)| closeness > 0.0)
        .map(|(i, closeness)| (i, radius - closeness))
}

/// System, stability monitor: stops the run when a particle lies inside a wall
/// (`wall_penetration`) or two particles seen by the water cluster (`clustering`),
/// and records the margins for the metrics.
pub fn check_particle_placement(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    walls: Res<WallLines>,
    clock: Res<StepClock>,
    limits: Res<StabilityLimits>,
    mut margins: ResMut<PlacementMargins>,
    mut instability: ResMut<Instability>,
) {
    if instability.0.is_some() {
        return;
    }
    refresh_neighbor_grid(&mut particles, &mut neighbors);
    let p = &*particles;
    let penetration =
        deepest_wall_penetration(&p.position, &p.phase, &walls.0, limits.wall_thickness);
    // The cost is the cell scan, whatever the radius: search out to l0 so that the
    // metrics show the margin.
    let radius = limits
        .spacing
        .max(limits.min_pair_distance)
        .min(neighbors.grid.max_radius());
    let cluster = closest_fluid_pair(
        &neighbors.grid,
        &p.position,
        &p.role,
        &p.wall_presence,
        radius,
    );
    *margins = PlacementMargins {
        max_wall_penetration: penetration.map_or(0.0, |(_, d)| d),
        min_pair_distance: cluster.map_or(radius, |(_, r)| r),
    };
    let l0 = limits.spacing;
    let failed = match (penetration, cluster) {
        (Some((i, depth)), _) if depth > limits.max_wall_penetration => Some((
            i,
            "wall_penetration",
            format!(
                "{:.3} l0 behind a wall line (limit {:.3} l0)",
                depth / l0,
                limits.max_wall_penetration / l0
            ),
        )),
        (_, Some((i, r))) if r < limits.min_pair_distance => Some((
            i,
            "clustering",
            format!(
                "a neighbour at {:.4} l0 (limit {:.4} l0)",
                r / l0,
                limits.min_pair_distance / l0
            ),
        )),
        _ => None,
    };
    if let Some((i, criterion, detail)) = failed {
        instability.0 = Some(diagnose(p, &clock, i, criterion, detail));
    }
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
