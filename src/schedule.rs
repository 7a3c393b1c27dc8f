//! The stages of a step, in order, and the schedules that run them.
//!
//! A step of the simulation runs these sets, chained in this order:
//!
//! 1. [`Stage::Gather`] — copy the particle components into the cell-sorted buffers;
//! 2. [`Stage::NeighborBuild`] — rebuild the neighbour grid when particles have moved
//!    half the skin that the last build chose (and re-sort the buffers with it);
//! 3. [`Stage::BodyForces`] — gravity;
//! 4. [`Stage::ViscousForces`] — viscosity (eq. 12);
//! 5. [`Stage::Predict`] — E-MPS predictor `u*`, `r*`;
//! 6. [`Stage::Pressure`] — number density, pressure, pressure-gradient corrector
//!    (eqs. 8–11);
//! 7. [`Stage::DemContacts`] — sand contacts (eqs. 13–15);
//! 8. [`Stage::FluidForceTransfer`] — drag and lift on the sand (eqs. 16–21);
//! 9. [`Stage::BedRelease`] — sand leaving the bed;
//! 10. [`Stage::Integrate`] — integration of the sand;
//! 11. [`Stage::Check`] — stability checks;
//! 12. [`Stage::Scatter`] — despawn the particles that the step removed, and write the
//!     state back to the components where some system needs them every step
//!     ([`scour_systems::particles::ComponentSync`]).
//!
//! After a step whose end is an output time, the observation schedule runs
//! [`Stage::Measure`] (metrics, probes) and then [`Stage::Record`] (recorders).
//!
//! Both schedules are single-threaded (parallelism lives inside the systems, in one
//! rayon pool) and refuse to build when two systems that touch the same data are
//! unordered: an ambiguity is a build error, not a race.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{LogLevel, ScheduleBuildSettings, ScheduleLabel, SingleThreadedExecutor};

/// The sets of a step, in execution order. Plug-ins add their systems to one of them.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Stage {
    /// Components → buffers (when they may differ), roles.
    Gather,
    /// Neighbour grid and cell sort.
    NeighborBuild,
    /// Body forces.
    BodyForces,
    /// Viscous forces.
    ViscousForces,
    /// E-MPS predictor.
    Predict,
    /// E-MPS pressure and corrector.
    Pressure,
    /// DEM contacts.
    DemContacts,
    /// Fluid forces on the sand.
    FluidForceTransfer,
    /// Bed release.
    BedRelease,
    /// Sand integration.
    Integrate,
    /// Stability checks.
    Check,
    /// Buffers → components (when needed every step), removals.
    Scatter,
    /// Metrics and probes (output steps only).
    Measure,
    /// Recorders (output steps only).
    Record,
}

impl Stage {
    /// The sets of a step, in order.
    pub const STEP: [Stage; 12] = [
        Stage::Gather,
        Stage::NeighborBuild,
        Stage::BodyForces,
        Stage::ViscousForces,
        Stage::Predict,
        Stage::Pressure,
        Stage::DemContacts,
        Stage::FluidForceTransfer,
        Stage::BedRelease,
        Stage::Integrate,
        Stage::Check,
        Stage::Scatter,
    ];

    /// The sets of the observation schedule, in order.
    pub const OBSERVE: [Stage; 2] = [Stage::Measure, Stage::Record];

    /// Which schedule runs this set.
    pub fn schedule(self) -> ScheduleKind {
        if Self::OBSERVE.contains(&self) {
            ScheduleKind::Observe
        } else {
            ScheduleKind::Step
        }
    }
}

/// The schedules of a simulation.
#[derive(ScheduleLabel, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScheduleKind {
    /// Before the first step and the first output: gather and neighbour build.
    Prepare,
    /// One time step.
    Step,
    /// Measurement and recording at output times.
    Observe,
    /// Settling of the sand before the run (gravity and DEM only).
    Settle,
    /// Once at the end of the run: outputs are finished.
    Finish,
}

/// An empty schedule of `kind` with its sets chained, single-threaded, with
/// ambiguity detection set to error.
pub fn new_schedule(kind: ScheduleKind) -> Schedule {
    let mut schedule = Schedule::new(kind);
    schedule.set_executor(SingleThreadedExecutor::new());
    schedule.set_build_settings(ScheduleBuildSettings {
        ambiguity_detection: LogLevel::Error,
        ..Default::default()
    });
    match kind {
        ScheduleKind::Step => {
            for pair in Stage::STEP.windows(2) {
                schedule.configure_sets(pair[0].before(pair[1]));
            }
        }
        ScheduleKind::Observe => {
            schedule.configure_sets((Stage::Measure, Stage::Record).chain());
        }
        ScheduleKind::Prepare => {
            schedule.configure_sets((Stage::Gather, Stage::NeighborBuild).chain());
        }
        ScheduleKind::Settle | ScheduleKind::Finish => {}
    }
    schedule
}
