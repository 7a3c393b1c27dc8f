//! Open boundaries of the channel: the inflow that feeds the weir and the free
//! outfall at the downstream end. Particles are created and removed as entities
//! (queued in the buffers, [`crate::particles::ParticleBuffers::spawn_at_step_end`]
//! and [`crate::particles::ParticleBuffers::remove_at_step_end`], which the scatter
//! applies), and counted, so that the water balance closes exactly:
//! emitted = removed + present − initial. The domain edge ([`domain`]) removes and
//! counts what leaves elsewhere.

pub mod domain;
pub mod inflow;
pub mod outflow;
pub mod tailwater;

use bevy_ecs::prelude::*;

/// Hands out particle ids for particles created during the run.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ParticleIds {
    /// The next unused id.
    pub next: u32,
}

impl ParticleIds {
    /// Takes `count` consecutive ids and returns the first.
    pub fn take(&mut self, count: u32) -> u32 {
        let first = self.next;
        self.next += count;
        first
    }
}
