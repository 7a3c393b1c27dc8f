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
}

/// System, integrate stage: removes the fluid particles and grains that have left.
pub fn drain_outflow(mut particles: ResMut<ParticleBuffers>, mut outflow: ResMut<Outflow>) {
    let leaves = |i: usize| {
        matches!(particles.phase[i], Phase::Fluid | Phase::Solid)
            & outflow.has_left(particles.position[i])
    };
    // A particle leaves every fifty steps or so (weir Case 2): a parallel test of
    // every slot first, then the serial removal only where one does. Serial, the
    // test was 1 % of Case 2's step.
    if !any_particle(particles.len(), leaves) {
        return;
    }
    for i in 0..particles.len() {
        let phase = particles.phase[i];
        if !matches!(phase, Phase::Fluid | Phase::Solid) || !outflow.has_left(particles.position[i])
        {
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
