//! Free outfall: particles downstream of `x_out`, or outside the domain anywhere, are
//! removed (despawned) and counted.

use bevy_ecs::prelude::*;

use crate::components::Phase;
use crate::parallel::any_particle;
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};

/// The outfall and its counts.
#[derive(Resource, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Outflow {
    /// Particles with `x > x_out` (m) leave.
    pub x: Real,
    /// Lower-left corner of the domain (m): particles below or left of it leave too.
    pub domain_min: Vector,
    /// Upper-right corner of the domain (m).
    pub domain_max: Vector,
    /// Fluid particles removed so far.
    pub fluid_removed_total: u64,
    /// Grains removed so far.
    pub grains_removed_total: u64,
}

impl Outflow {
    /// Whether a particle at `p` has left.
    #[inline]
    pub fn has_left(&self, p: Vector) -> bool {
        !(p.x <= self.x && p.cmpge(self.domain_min).all() && p.cmple(self.domain_max).all())
    }

    /// Whether a particle of `phase` at `p` leaves: water and grains that have left.
    #[inline]
    fn takes(&self, phase: Phase, p: Vector) -> bool {
        matches!(phase, Phase::Fluid | Phase::Solid) & self.has_left(p)
    }
}

/// System, integrate stage: removes the fluid particles and grains that have left.
pub fn drain_outflow(mut particles: ResMut<ParticleBuffers>, mut outflow: ResMut<Outflow>) {
    // A particle leaves every fifty steps or so (weir Case 2): a parallel test of
    // every slot first, then the serial removal only where one does. Serial, the
    // test was 1 % of Case 2's step.
    let p = &*particles;
    if !any_particle(p.len(), |i| outflow.takes(p.phase[i], p.position[i])) {
        return;
    }
    for i in 0..particles.len() {
        let phase = particles.phase[i];
        if !outflow.takes(phase, particles.position[i]) {
            continue;
        }
        particles.remove_at_step_end(i);
        if phase == Phase::Fluid {
            outflow.fluid_removed_total += 1;
        } else {
            outflow.grains_removed_total += 1;
        }
    }
}
