//! What a run is and how it ended: the types that the run loop, the simulation and
//! the outputs (recorder, scour metrics, checkpoints) share. They depend on nothing
//! but the scene, so that every layer above can read them and none reads another
//! layer's internals for them.

use std::path::PathBuf;

use bevy_ecs::prelude::*;

use crate::scene::Scene;

/// Where the run writes its outputs; inserted by the run loop. Without it the recorder
/// records nothing (a simulation driven from a test or a study).
#[derive(Resource, Clone, Debug)]
pub struct OutputDirectory(pub PathBuf);

/// How the run ended, set before the finish schedule runs.
#[derive(Resource, Clone, Debug, Default)]
pub struct RunOutcome {
    /// `completed`, `unstable` or `interrupted`.
    pub status: String,
    /// Steps run.
    pub steps: u64,
    /// Simulated time reached (s).
    pub time_s: f64,
    /// The diagnosis as JSON, when not completed.
    pub diagnosis: Option<String>,
}

/// The scene, for recorders and other outputs.
#[derive(Resource, Clone, Debug)]
pub struct SceneResource {
    /// The scene, overrides applied. Boxed: bevy keeps each resource in a column of
    /// 64 slots of its size, and a scene is 680 bytes.
    pub scene: Box<Scene>,
    /// Its file name.
    pub file_name: String,
    /// Its text.
    pub text: String,
}

/// How the settling went.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SettlingReport {
    /// Settling time (s).
    pub time_s: f64,
    /// Settling steps.
    pub steps: u64,
    /// Largest grain speed at the end (m/s).
    pub max_grain_speed_m_s: f64,
    /// Whether the grains came to rest before the time was up.
    pub at_rest: bool,
    /// Water particles removed because the grains had settled into them.
    pub displaced_water: usize,
}
