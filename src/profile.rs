//! Wall-clock time per stage and per system (`scour run --profile`).
//!
//! A stamp system runs between every two consecutive stages of the step and
//! observation schedules and charges the time since the previous stamp to the stage
//! that just ended. Stamps are always scheduled and idle until profiling is turned
//! on (they find no [`StageTimes`]): turning it on then rebuilds no schedule, which
//! had briefly held the schedules' graphs twice next to every particle buffer, the
//! peak of the heap of a small run. They touch nothing but their own resources, so
//! the simulation is the same with and without them.
//!
//! Per system, every system that a plug-in adds to those schedules carries a run
//! condition that always holds ([`stamp_system`]). The executor is single-threaded and
//! evaluates a system's conditions just before it runs, so each such stamp ends the
//! time of the system before it; the next stage stamp ends the last one. bevy keeps
//! its executor's system list private, so the names come afterwards from
//! [`Schedule::systems`], in the same execution order.

use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleConfigs;
use bevy_ecs::system::ScheduleSystem;
use serde::Serialize;

use crate::schedule::{ScheduleKind, Stage};

/// Accumulated wall time per stage.
#[derive(Resource, Default, Debug)]
pub struct StageTimes {
    since: Option<Instant>,
    seconds: BTreeMap<Stage, f64>,
}

impl StageTimes {
    fn stamp(&mut self, ended: Option<Stage>) {
        let now = Instant::now();
        if let (Some(stage), Some(since)) = (ended, self.since) {
            *self.seconds.entry(stage).or_default() += (now - since).as_secs_f64();
        }
        self.since = Some(now);
    }
}

/// One line of the profile.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct StageProfile {
    /// The stage.
    pub stage: String,
    /// Wall time spent in it (s).
    pub seconds: f64,
    /// Its share of the profiled time.
    pub fraction: f64,
}

/// Wall time per system of the step and observation schedules, in execution order.
#[derive(Resource, Default, Debug)]
pub struct SystemTimes {
    enabled: AtomicBool,
    clocks: Mutex<[SystemClock; 2]>,
}

/// The per-system clock of one schedule.
#[derive(Default, Debug)]
struct SystemClock {
    /// Index of the next system to start in this run of the schedule.
    next: usize,
    /// Start of the system now running.
    since: Option<Instant>,
    /// Stage of the systems now starting.
    stage: Option<Stage>,
    /// Seconds and stage of each system, by execution index.
    systems: Vec<(f64, Option<Stage>)>,
}

impl SystemClock {
    fn end_current(&mut self, now: Instant) {
        if let (Some(since), Some(current)) = (self.since.take(), self.next.checked_sub(1)) {
            self.systems[current].0 += (now - since).as_secs_f64();
        }
    }
}

impl SystemTimes {
    /// Starts the clocks (the stamps are always scheduled, and idle until then).
    pub fn enable(&self) {
        self.enabled.store(true, Ordering::Relaxed);
    }

    fn clock(kind: ScheduleKind) -> usize {
        usize::from(kind == ScheduleKind::Observe)
    }

    /// Ends the running system of schedule `kind` now, then lets `next` update the
    /// clock; nothing while profiling is off.
    fn stamp(&self, kind: ScheduleKind, next: impl FnOnce(&mut SystemClock, Instant)) {
        if !self.enabled.load(Ordering::Relaxed) {
            return;
        }
        let now = Instant::now();
        let mut clocks = self.clocks.lock().expect("no panic while stamping");
        let clock = &mut clocks[Self::clock(kind)];
        clock.end_current(now);
        next(clock, now);
    }

    /// A system starts: the one before it ends.
    fn start_system(&self, kind: ScheduleKind) {
        self.stamp(kind, |clock, now| {
            if clock.systems.len() <= clock.next {
                clock.systems.push((0.0, clock.stage));
            }
            clock.next += 1;
            clock.since = Some(now);
        });
    }

    /// A stage boundary: the running system ends; `stage` starts (`None` after the
    /// last one).
    fn stage_boundary(&self, kind: ScheduleKind, stage: Option<Stage>, first: bool) {
        self.stamp(kind, |clock, _| {
            if first {
                clock.next = 0;
            }
            clock.stage = stage;
        });
    }
}

/// Run condition that starts the clock of the system it is attached to; always true.
pub fn stamp_system(kind: ScheduleKind) -> impl Fn(Res<SystemTimes>) -> bool + Clone {
    move |times: Res<SystemTimes>| {
        times.start_system(kind);
        true
    }
}

/// Attaches [`stamp_system`] to every system of `configs`, one by one (a condition on
/// a group would run once for the whole group).
pub fn with_system_stamps(
    configs: ScheduleConfigs<ScheduleSystem>,
    kind: ScheduleKind,
) -> ScheduleConfigs<ScheduleSystem> {
    match configs {
        ScheduleConfigs::ScheduleConfig(_) => configs.run_if(stamp_system(kind)),
        ScheduleConfigs::Configs {
            configs,
            collective_conditions,
            metadata,
        } => ScheduleConfigs::Configs {
            configs: configs
                .into_iter()
                .map(|c| with_system_stamps(c, kind))
                .collect(),
            collective_conditions,
            metadata,
        },
    }
}

/// One system's line of the profile.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct SystemProfile {
    /// The stage it runs in.
    pub stage: String,
    /// The system's name.
    pub system: String,
    /// Wall time spent in it (s).
    pub seconds: f64,
    /// Its share of the profiled time.
    pub fraction: f64,
}

/// The per-system profile of the step and observation schedules, in execution order:
/// `names` are the stamped systems of each schedule (step first), in execution order.
pub fn system_profile(times: &SystemTimes, names: [Vec<String>; 2]) -> Vec<SystemProfile> {
    let clocks = times.clocks.lock().expect("no panic while stamping");
    let total: f64 = clocks
        .iter()
        .flat_map(|c| c.systems.iter().map(|s| s.0))
        .sum();
    clocks
        .iter()
        .zip(names)
        .flat_map(|(clock, names)| {
            clock
                .systems
                .iter()
                .enumerate()
                .map(move |(k, &(seconds, stage))| SystemProfile {
                    stage: stage.map_or_else(String::new, |s| format!("{s:?}")),
                    system: names
                        .get(k)
                        .cloned()
                        .unwrap_or_else(|| format!("system {k}")),
                    seconds,
                    fraction: seconds / total.max(1e-300),
                })
        })
        .collect()
}

/// The k-th stage boundary of a schedule, where a stamp runs.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Boundary(usize);

/// Whether `system` (its short name) is a stage stamp of [`add_stamps`].
pub fn is_stage_stamp(system: &str) -> bool {
    system.starts_with("add_stamps::")
}

/// Adds the stamps to the step and observation schedules.
pub fn add_stamps(step: &mut Schedule, observe: &mut Schedule) {
    let boundaries = |stages: &[Stage], schedule: &mut Schedule, kind: ScheduleKind| {
        for k in 0..=stages.len() {
            let ended = k.checked_sub(1).map(|j| stages[j]);
            let starts = stages.get(k).copied();
            let stamp = move |times: Option<ResMut<StageTimes>>, systems: Res<SystemTimes>| {
                if let Some(mut times) = times {
                    times.stamp(ended);
                }
                systems.stage_boundary(kind, starts, k == 0);
            };
            schedule.add_systems(stamp.in_set(Boundary(k)));
            if let Some(previous) = ended {
                schedule.configure_sets(Boundary(k).after(previous).after(Boundary(k - 1)));
            }
            if let Some(&next) = stages.get(k) {
                schedule.configure_sets(Boundary(k).before(next));
            }
        }
    };
    boundaries(&Stage::STEP, step, ScheduleKind::Step);
    boundaries(&Stage::OBSERVE, observe, ScheduleKind::Observe);
}

/// The profile: every stage that took time, in schedule order.
pub fn profile(times: &StageTimes) -> Vec<StageProfile> {
    let total: f64 = times.seconds.values().sum();
    Stage::STEP
        .iter()
        .chain(Stage::OBSERVE.iter())
        .filter_map(|stage| {
            let seconds = *times.seconds.get(stage)?;
            Some(StageProfile {
                stage: format!("{stage:?}"),
                seconds,
                fraction: seconds / total.max(1e-300),
            })
        })
        .collect()
}
