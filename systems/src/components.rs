//! Components of a particle entity.
//!
//! Every particle — water, wall, dummy wall or sand — is an entity with the same core
//! components, so that they share one table and are gathered in one pass. Models add
//! their own components; the hot loops never iterate the `World` directly but work on
//! the cell-sorted copy in [`crate::particles::ParticleBuffers`].

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::real::{Real, Vector};

/// Position of the particle centre (m).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Position(pub Vector);

/// Velocity (m/s).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Velocity(pub Vector);

/// Fluid pressure carried by the particle (Pa); zero for particles that carry none.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Pressure(pub Real);

/// Stable identifier, unique over the run: diagnostics name particles by it, and it
/// breaks ties in every ordering so that results do not depend on table layout.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ParticleId(pub u32);

/// Whether a sand particle is still part of the bed (and so acts as a wall for the
/// water, eq. 8). Meaningless for the other phases.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BedBound(pub bool);

/// Angular velocity of a grain about the axis normal to the plane (rad/s,
/// counter-clockwise positive). Grains only: the other particles do not spin.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AngularVelocity(pub Real);

/// Index of the particle in the cell-sorted buffers; [`BufferSlot::UNASSIGNED`] for a
/// particle that has not been gathered yet (just spawned).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferSlot(pub u32);

impl BufferSlot {
    /// Marks a particle that the next gather must place.
    pub const UNASSIGNED: Self = Self(u32::MAX);
}

/// What a particle is.
#[derive(
    Component, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize,
)]
#[repr(u8)]
pub enum Phase {
    /// Water, moved by E-MPS.
    Fluid = 0,
    /// Fixed wall particle: counts in the number density and carries pressure.
    Wall = 1,
    /// Fixed dummy particle behind the wall: counts in the number density only, so
    /// that wall particles see a full neighbourhood.
    DummyWall = 2,
    /// Sand grain, moved by DEM.
    Solid = 3,
}

impl Phase {
    /// Every phase, in column order of the outputs.
    pub const ALL: [Phase; 4] = [Phase::Fluid, Phase::Wall, Phase::DummyWall, Phase::Solid];

    /// Snake-case name used in output columns (`n_fluid`, `n_wall`, …).
    pub fn name(self) -> &'static str {
        match self {
            Phase::Fluid => "fluid",
            Phase::Wall => "wall",
            Phase::DummyWall => "dummy_wall",
            Phase::Solid => "solid",
        }
    }
}

/// The components every particle is spawned with.
#[derive(Bundle, Clone, Copy, Debug)]
pub struct ParticleBundle {
    /// Stable identifier.
    pub id: ParticleId,
    /// Phase.
    pub phase: Phase,
    /// Position (m).
    pub position: Position,
    /// Velocity (m/s).
    pub velocity: Velocity,
    /// Pressure (Pa).
    pub pressure: Pressure,
    /// Bed-bound flag (sand only).
    pub bed_bound: BedBound,
    /// Slot in the solver buffers.
    pub slot: BufferSlot,
}

impl ParticleBundle {
    /// A particle at rest at `position`.
    pub fn at_rest(id: u32, phase: Phase, position: Vector) -> Self {
        Self {
            id: ParticleId(id),
            phase,
            position: Position(position),
            velocity: Velocity(Vector::ZERO),
            pressure: Pressure(0.0),
            bed_bound: BedBound(phase == Phase::Solid),
            slot: BufferSlot::UNASSIGNED,
        }
    }
}
