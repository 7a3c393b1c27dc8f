//! Plug-ins: how effects become systems.
//!
//! Every effect of a scene's `effects` list is provided by a [`Plugin`] found by name
//! in the [`Registry`]. The built-in effects are registered through the same API as a
//! researcher's own: there is no privileged path. A plug-in checks that the scene can
//! support it, then adds its resources, metrics columns and systems to the named
//! [`Stage`]s of the schedule.

use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleConfigs;
use bevy_ecs::system::ScheduleSystem;

use crate::metrics::Metrics;
use crate::scene::Scene;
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
    pub(crate) output_slots: usize,
}

/// The k-th group of output systems (measure and record stages), chained in the order
/// the plug-ins add them: outputs may re-sort the buffers, so their order is part of
/// the result and must not be left to the scheduler.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct OutputSlot(pub usize);

impl SimulationBuilder<'_> {
    /// Adds systems to a stage (a set of the step or the observation schedule).
    /// Systems of the measure and record stages run in the order they are added.
    pub fn add_systems<M>(
        &mut self,
        stage: Stage,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        let configs: ScheduleConfigs<ScheduleSystem> = systems.into_configs().in_set(stage);
        match stage.schedule() {
            ScheduleKind::Observe => {
                let slot = OutputSlot(self.output_slots);
                self.output_slots += 1;
                if slot.0 == 0 {
                    self.observe.configure_sets(slot.in_set(stage));
                } else {
                    self.observe
                        .configure_sets(slot.in_set(stage).after(OutputSlot(slot.0 - 1)));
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
    /// it ends ([`crate::recorder::RunOutcome`] says how): outputs are finished there.
    pub fn add_finish_systems<M>(
        &mut self,
        systems: impl IntoScheduleConfigs<ScheduleSystem, M>,
    ) -> &mut Self {
        self.finish.add_systems(systems);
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

    /// Refuses a scene that cannot support the effect (e.g. no fluid for a fluid
    /// model). The message is reported against the scene's `effects` field.
    fn check(&self, _scene: &SceneContext) -> Result<(), String> {
        Ok(())
    }

    /// Adds the effect's resources, metrics and systems.
    fn build(&self, builder: &mut SimulationBuilder);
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

    /// The engine core and every built-in effect.
    pub fn with_builtin_effects() -> Self {
        let mut registry = Self::empty();
        crate::effects::register_builtin(&mut registry);
        registry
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
