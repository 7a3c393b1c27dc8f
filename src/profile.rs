//! Wall-clock time per stage (`scour run --profile`).
//!
//! A stamp system runs between every two consecutive stages of the step and
//! observation schedules and charges the time since the previous stamp to the stage
//! that just ended. Stamps are only scheduled when profiling is on; they touch nothing
//! but their own resource, so the simulation is the same with and without them.

use std::collections::BTreeMap;
use std::time::Instant;

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::schedule::Stage;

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

/// The k-th stage boundary of a schedule, where a stamp runs.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Boundary(usize);

/// Adds the stamps to the step and observation schedules.
pub fn add_stamps(step: &mut Schedule, observe: &mut Schedule) {
    let boundaries = |stages: &[Stage], schedule: &mut Schedule| {
        for k in 0..=stages.len() {
            let ended = k.checked_sub(1).map(|j| stages[j]);
            let stamp = move |mut times: ResMut<StageTimes>| times.stamp(ended);
            schedule.add_systems(stamp.in_set(Boundary(k)));
            if let Some(previous) = ended {
                schedule.configure_sets(Boundary(k).after(previous).after(Boundary(k - 1)));
            }
            if let Some(&next) = stages.get(k) {
                schedule.configure_sets(Boundary(k).before(next));
            }
        }
    };
    boundaries(&Stage::STEP, step);
    boundaries(&Stage::OBSERVE, observe);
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
