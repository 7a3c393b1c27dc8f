//! The edge of the domain: a water particle or grain that leaves the domain box is
//! removed and counted, so that no particle escapes uncounted and none drifts outside
//! the neighbour grid. (The `outflow` effect removes what leaves through the outfall
//! first, and counts it as outflow.)

use bevy_ecs::prelude::*;

use crate::components::Phase;
use crate::parallel::any_particle;
use crate::particles::ParticleBuffers;
use crate::real::Vector;

/// The domain box and the particles that left it.
#[derive(Resource, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DomainExits {
    /// Lower-left corner of the domain (m).
    pub min: Vector,
    /// Upper-right corner of the domain (m).
    pub max: Vector,
    /// Water particles that left so far.
    pub fluid_total: u64,
    /// Grains that left so far.
    pub grains_total: u64,
    /// Whether the domain is periodic along x (effect `periodic_x`): nothing leaves
    /// through its ends, which the neighbour build wraps round.
    #[serde(default)]
    pub periodic_x: bool,
}

impl DomainExits {
    /// Whether `p` lies outside the domain (a non-finite position is left to the
    /// finiteness check).
    #[inline]
    pub fn is_outside(&self, p: Vector) -> bool {
        // Branch-free: tested for every particle at every step.
        let inside_x = self.periodic_x | ((p.x >= self.min.x) & (p.x <= self.max.x));
        let inside = inside_x & (p.y >= self.min.y) & (p.y <= self.max.y);
        p.is_finite() & !inside
    }
}

/// System, check stage (core): removes the moving particles outside the domain and
/// counts them.
pub fn remove_escaped_particles(
    mut particles: ResMut<ParticleBuffers>,
    mut exits: ResMut<DomainExits>,
) {
    let bounds = exits.clone();
    let escaped = |p: &ParticleBuffers, i: usize| {
        matches!(p.phase[i], Phase::Fluid | Phase::Solid) & bounds.is_outside(p.position[i])
    };
    // Escapes are rare: one parallel test, and the removals only when there are some.
    if !any_particle(particles.len(), |i| escaped(&particles, i)) {
        return;
    }
    for i in 0..particles.len() {
        if !escaped(&particles, i) {
            continue;
        }
        let phase = particles.phase[i];
        // The outfall (integrate stage) may have taken it already this step: count
        // each particle once.
        if !particles.remove_at_step_end(i) {
            continue;
        }
        match phase {
            Phase::Fluid => exits.fluid_total += 1,
            _ => exits.grains_total += 1,
        }
    }
}
