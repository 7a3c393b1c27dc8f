//! `scour`: an E-MPS/DEM engine for local scour below weirs and groundsills.
//!
//! The engine side of the project: scene loading and validation ([`scene`], [`setup`]),
//! effect → plug-in wiring ([`plugin`], [`effects`]), the ordered stages of a step
//! ([`schedule`]), the simulation and its run loop ([`simulation`], [`run`]). The physics
//! lives in the `scour-systems` crate, re-exported as [`physics`].
//!
//! ```no_run
//! use scour::prelude::*;
//!
//! let source = SceneSource::load("scenes/dam_break.ron".as_ref())?;
//! let mut simulation = Simulation::new(source, &Registry::with_builtin_effects())?;
//! for _ in 0..100 {
//!     simulation.step();
//! }
//! println!("{:?}", simulation.observe().get("front_x_m"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod channel_ends;
pub mod checkpoint;
pub mod cli;
pub mod effects;
pub mod error;
pub mod foxglove_layout;
pub mod live;
pub mod measure;
pub mod metrics;
pub mod outputs;
pub mod periodic;
pub mod plugin;
pub mod profile;
pub mod recorder;
pub mod run;
pub mod run_info;
pub mod scene;
pub mod schedule;
pub mod scour_outputs;
pub mod series;
pub mod setup;
pub mod simulation;
pub mod study;
pub mod weir_experiment;

pub use scour_systems as physics;

/// The common surface: `use scour::prelude::*;`.
pub mod prelude {
    pub use crate::error::SceneError;
    pub use crate::metrics::Metrics;
    pub use crate::plugin::{Plugin, Registry, SceneContext, SimulationBuilder};
    pub use crate::run::{Progress, RunOptions, RunStatus, Summary, resume, run};
    pub use crate::scene::{Scene, SceneSource};
    pub use crate::schedule::Stage;
    pub use crate::series::{TimeSeries, simulate};
    pub use crate::simulation::{BuildError, Simulation};
}
