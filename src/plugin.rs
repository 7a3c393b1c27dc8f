//! Plug-ins: how effects become systems.
//!
//! Every effect of a scene's `effects` list is provided by a [`Plugin`] found by name
//! in the [`Registry`]. The built-in effects are registered through the same API as a
//! researcher's own: there is no privileged path. A plug-in names the effects it
//! [requires](Plugin::requires), may declare a typed [section](Plugin::parameters) of
//! the scene's `parameters` map, checks that the scene can support it, then adds its
//! resources, metrics columns and systems to the named [`Stage`]s of the schedule.
//!
//! A system of the step works on the cell-sorted
//! [`ParticleBuffers`](scour_systems::particles::ParticleBuffers), adds particles with
//! [`ParticleBuffers::spawn_at_step_end`](scour_systems::particles::ParticleBuffers::spawn_at_step_end)
//! and removes them with
//! [`ParticleBuffers::remove_at_step_end`](scour_systems::particles::ParticleBuffers::remove_at_step_end).
//! One that queries particle components, or has `Commands`, is served too: the engine
//! then writes the components back and gathers them at every step, so that it sees
//! them current and its edits count ([`scour_systems::particles::ComponentSync`]);
//! without one, the components follow at outputs only, which spares the step two
//! copies of the state.
//!
//! ```
//! use bevy_ecs::prelude::*;
//! use scour::plugin::{EffectParameters, ParameterSection};
//! use scour::prelude::*;
//! use scour::physics::particles::ParticleBuffers;
//!
//! /// `parameters: {"damping": (factor_per_step: 0.99)}`
//! #[derive(Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
//! #[serde(deny_unknown_fields)]
//! struct DampingParameters {
//!     /// Velocity factor per step (1).
//!     factor_per_step: f64,
//! }
//!
//! impl Default for DampingParameters {
//!     fn default() -> Self {
//!         Self { factor_per_step: 0.99 }
//!     }
//! }
//!
//! impl EffectParameters for DampingParameters {
//!     fn validate(&self) -> Result<(), (&'static str, String)> {
//!         if (0.0..=1.0).contains(&self.factor_per_step) {
//!             Ok(())
//!         } else {
//!             Err(("factor_per_step", "must lie in [0, 1]".into()))
//!         }
//!     }
//! }
//!
//! struct Damping;
//!
//! fn damp(mut particles: ResMut<ParticleBuffers>, parameters: Res<DampingParameters>) {
//!     for u in &mut particles.velocity {
//!         *u *= parameters.factor_per_step;
//!     }
//! }
//!
//! impl Plugin for Damping {
//!     fn effect(&self) -> &'static str {
//!         "damping"
//!     }
//!     fn summary(&self) -> &'static str {
//!         "damps every velocity by a factor per step"
//!     }
//!     fn requires(&self) -> &'static [&'static str] {
//!         &["gravity"]
//!     }
//!     fn parameters(&self) -> Option<ParameterSection> {
//!         Some(ParameterSection::of::<DampingParameters>())
//!     }
//!     fn build(&self, builder: &mut SimulationBuilder) {
//!         let parameters: DampingParameters = builder.parameters();
//!         builder.world.insert_resource(parameters);
//!         builder.add_systems(Stage::Integrate, damp);
//!     }
//! }
//!
//! let mut registry = Registry::with_builtin_effects();
//! registry.register(Damping);
//! ```

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleConfigs;
use bevy_ecs::system::ScheduleSystem;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::SceneError;
use crate::metrics::Metrics;
use crate::scene::{Scene, SceneSource};
use crate::schedule::{ScheduleKind, Stage};
use crate::setup::InitialParticles;
use scour_systems::components::Phase;

/// What a plug-in may inspect before it is built.
pub struct SceneContext<'a> {
    /// The scene, overrides applied.
    pub scene: &'a Scene,
    /// The particles it generates.
    pub particles: &'a InitialParticles,
}

impl SceneContext<'_> {
    /// Number of initial particles of `phase`.
    pub fn count(&self, phase: Phase) -> usize {
        self.particles.count(phase)
    }
}

/// Where a plug-in puts its systems and resources.
pub struct SimulationBuilder<'a> {
    /// The world of the simulation.
    pub world: &'a mut World,
    /// The scene.
    pub scene: &'a Scene,
    pub(crate) prepare: &'a mut Schedule,
    pub(crate) step: &'a mut Schedule,
    pub(crate) observe: &'a mut Schedule,
    pub(crate) settle: &'a mut Schedule,
    pub(crate) finish: &'a mut Schedule,
    /// Output slots taken so far in [`Stage::Measure`] and [`Stage::Record`].
    pub(crate) output_slots: [usize; 2],
    /// The effect being built (empty for the core).
    pub(crate) effect: &'static str,
}

/// The k-th group of output systems of a stage (measure or record), chained in the
/// order the plug-ins add them: outputs may re-sort the buffers, so their order is
/// part of the result and must not be left to the scheduler.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct OutputSlot(pub Stage, pub usize);
impl SimulationBuilder<'_> {
    /// Adds systems to a stage (a set of the step or the observation schedule).
    /// Systems of the measure and record stages run in the order they are added.
    pub fn add_systems<M>(
        &mut self,
        stage: Stage,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        let configs: ScheduleConfigs<ScheduleSystem> = systems.into_configs().in_set(stage);
        let configs = crate::profile::with_system_stamps(configs, stage.schedule());
        match stage.schedule() {
            ScheduleKind::Observe => {
                let taken = &mut self.output_slots[usize::from(stage == Stage::Record)];
                let slot = OutputSlot(stage, *taken);
                *taken += 1;
                if slot.1 == 0 {
                    self.observe.configure_sets(slot.in_set(stage));
                } else {
                    self.observe
                        .configure_sets(slot.in_set(stage).after(OutputSlot(stage, slot.1 - 1)));
                }
                self.observe.add_systems(configs.in_set(slot))
            }
            _ => self.step.add_systems(configs),
        };
        self
    }

    /// Adds systems to the preparation schedule that runs once before the first
    /// output (to fill the buffers that measurements read).
    pub fn add_prepare_systems<M>(
        &mut self,
        stage: Stage,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        self.prepare
            .add_systems(systems.into_configs().in_set(stage));
        self
    }

    /// Adds systems to the settling schedule, which runs before the first step while
    /// the scene's `settling` lasts (gravity and DEM only).
    pub fn add_settle_systems<M>(
        &mut self,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        self.settle.add_systems(systems);
        self
    }

    /// Adds systems to the finish schedule, which runs once when the run ends, however
    /// it ends ([`crate::run_info::RunOutcome`] says how): outputs are finished there.
    pub fn add_finish_systems<M>(
        &mut self,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        self.finish.add_systems(systems);
        self
    }

    /// The parameters of the effect being built: its section of the scene's
    /// `parameters` map, or the defaults when the scene has none. The section was
    /// checked against `T` when the scene was validated.
    ///
    /// # Panics
    /// If `T` is not the type the effect declared in [`Plugin::parameters`].
    pub fn parameters<T: EffectParameters>(&self) -> T {
        parse_section::<T>(self.scene.parameters.get(self.effect)).unwrap_or_else(|e| {
            panic!(
                "effect `{}` reads parameters of a type other than the one it declared: {}",
                self.effect, e.message
            )
        })
    }

    /// Declares a resource that changes during a run (counters, histories, state of
    /// an output): a checkpoint saves it and a resumed run gets it back, so the run
    /// goes on bit for bit. Constants built from the scene need no declaration.
    pub fn checkpoint<R: Resource + serde::Serialize + serde::de::DeserializeOwned>(
        &mut self,
    ) -> &mut Self {
        self.world
            .resource_mut::<crate::checkpoint::CheckpointRegistry>()
            .resource::<R>();
        self
    }

    /// Declares a component of the particle entities that changes during a run (see
    /// [`Self::checkpoint`]); saved by particle id.
    pub fn checkpoint_component<C: Component + serde::Serialize + serde::de::DeserializeOwned>(
        &mut self,
    ) -> &mut Self {
        self.world
            .resource_mut::<crate::checkpoint::CheckpointRegistry>()
            .component::<C>();
        self
    }

    /// Registers a `metrics.csv` column.
    pub fn add_metric(&mut self, name: &str) -> &mut Self {
        self.world.resource_mut::<Metrics>().register(name);
        self
    }
}

/// A provider of one effect.
pub trait Plugin: Send + Sync + 'static {
    /// The effect's name in a scene's `effects` list.
    fn effect(&self) -> &'static str;

    /// One line for `scour check` and the list of known effects.
    fn summary(&self) -> &'static str;

    /// Effects that must be listed with this one (checked before anything is built).
    fn requires(&self) -> &'static [&'static str] {
        &[]
    }

    /// The typed section of the scene's `parameters` map that configures the effect,
    /// if it has one (read in [`Plugin::build`] with [`SimulationBuilder::parameters`]).
    fn parameters(&self) -> Option<ParameterSection> {
        None
    }

    /// Refuses a scene that cannot support the effect (e.g. no fluid for a fluid
    /// model). The message is reported against the scene's `effects` field.
    fn check(&self, _scene: &SceneContext) -> Result<(), String> {
        Ok(())
    }

    /// Adds the effect's resources, metrics and systems.
    fn build(&self, builder: &mut SimulationBuilder);
}

/// The typed parameters of an effect: a serde struct (with
/// `#[serde(deny_unknown_fields)]`, so that a misspelt field is an error) with defaults
/// for a scene that gives no section.
pub trait EffectParameters: Serialize + DeserializeOwned + Default + Send + Sync + 'static {
    /// Checks what the types cannot (ranges, relations): `Err((field, message))`.
    fn validate(&self) -> Result<(), (&'static str, String)> {
        Ok(())
    }
}

/// What is wrong with a section of `parameters`.
#[derive(Clone, Debug)]
pub struct ParameterError {
    /// The field inside the section, when known.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

/// How the engine checks and shows an effect's section of `parameters`; made by
/// [`ParameterSection::of`] from the section's type.
#[derive(Clone, Copy)]
pub struct ParameterSection {
    resolve: fn(Option<&ron::Value>) -> Result<String, ParameterError>,
}

impl ParameterSection {
    /// The section of type `T`.
    pub fn of<T: EffectParameters>() -> Self {
        Self {
            resolve: |value| {
                parse_section::<T>(value)
                    .map(|parameters| ron::to_string(&parameters).expect("parameters serialise"))
            },
        }
    }

    /// Checks a section (`None`: the scene gives none) and returns the parameters in
    /// effect, defaults filled in, as RON.
    pub fn resolve(&self, value: Option<&ron::Value>) -> Result<String, ParameterError> {
        (self.resolve)(value)
    }
}

fn parse_section<T: EffectParameters>(value: Option<&ron::Value>) -> Result<T, ParameterError> {
    let parameters = match value {
        None => T::default(),
        Some(value) => value.clone().into_rust::<T>().map_err(|e| {
            let field = match &e {
                ron::Error::NoSuchStructField { found, .. } => Some(found.clone()),
                ron::Error::MissingStructField { field, .. } => Some((*field).to_owned()),
                _ => None,
            };
            ParameterError {
                field,
                message: e.to_string(),
            }
        })?,
    };
    parameters
        .validate()
        .map_err(|(field, message)| ParameterError {
            field: Some(field.to_owned()),
            message,
        })?;
    Ok(parameters)
}

/// Checks the scene's effects against the registry: every effect is known and listed
/// once, the effects it requires are listed, every section of `parameters` belongs to
/// a listed effect that declares one and has the declared type.
pub fn check_effects(source: &SceneSource, registry: &Registry) -> Result<(), SceneError> {
    let scene = &source.scene;
    let known = registry.known_effects();
    for (k, effect) in scene.effects.iter().enumerate() {
        let Some(plugin) = registry.get(effect) else {
            return Err(crate::setup::effect_invalid(
                source,
                k,
                format!(
                    "unknown effect `{effect}`; known effects: {}",
                    known.join(", ")
                ),
            ));
        };
        if scene.effects[..k].contains(effect) {
            return Err(crate::setup::effect_invalid(
                source,
                k,
                format!("effect `{effect}` is listed twice"),
            ));
        }
        if let Some(missing) = plugin
            .requires()
            .iter()
            .find(|r| !scene.effects.iter().any(|e| e == *r))
        {
            return Err(crate::setup::effect_invalid(
                source,
                k,
                format!("effect `{effect}` requires the effect `{missing}`; add it to `effects`"),
            ));
        }
    }
    for (name, value) in &scene.parameters {
        let field = format!("parameters.{name}");
        let Some(plugin) = registry.get(name) else {
            return Err(source.invalid(
                &field,
                format!(
                    "no effect `{name}` is known; known effects: {}",
                    known.join(", ")
                ),
            ));
        };
        if !scene.effects.iter().any(|e| e == name) {
            return Err(source.invalid(
                &field,
                format!("parameters of effect `{name}`, which `effects` does not list"),
            ));
        }
        let Some(section) = plugin.parameters() else {
            return Err(source.invalid(&field, format!("effect `{name}` takes no parameters")));
        };
        section.resolve(Some(value)).map_err(|e| match e.field {
            Some(inner) => source.invalid(&format!("{field}.{inner}"), e.message),
            None => source.invalid(&field, e.message),
        })?;
    }
    Ok(())
}

/// The plug-ins a simulation can use: the engine core, which every simulation runs,
/// and the effects, which run when a scene lists them.
pub struct Registry {
    core: Vec<Box<dyn Plugin>>,
    effects: Vec<Box<dyn Plugin>>,
}

impl Registry {
    /// A registry with nothing in it.
    pub fn empty() -> Self {
        Self {
            core: Vec::new(),
            effects: Vec::new(),
        }
    }

    /// Adds a plug-in that every simulation runs (engine core).
    pub fn register_core(&mut self, plugin: impl Plugin) -> &mut Self {
        self.core.push(Box::new(plugin));
        self
    }

    /// Adds an effect plug-in.
    ///
    /// # Panics
    /// If an effect of the same name is registered already.
    pub fn register(&mut self, plugin: impl Plugin) -> &mut Self {
        assert!(
            self.get(plugin.effect()).is_none(),
            "effect `{}` is registered twice",
            plugin.effect()
        );
        self.effects.push(Box::new(plugin));
        self
    }

    /// The plug-in of an effect.
    pub fn get(&self, effect: &str) -> Option<&dyn Plugin> {
        self.effects
            .iter()
            .find(|p| p.effect() == effect)
            .map(|p| p.as_ref())
    }

    /// Names of the known effects, in registration order.
    pub fn known_effects(&self) -> Vec<&'static str> {
        self.effects.iter().map(|p| p.effect()).collect()
    }

    /// The core plug-ins.
    pub fn core(&self) -> impl Iterator<Item = &dyn Plugin> {
        self.core.iter().map(|p| p.as_ref())
    }
}

impl Default for Registry {
    fn default() -> Self {
        Self::with_builtin_effects()
    }
}
