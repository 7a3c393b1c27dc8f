//! An example plug-in for `scour`, written as a researcher would: outside the engine,
//! against its public API only.
//!
//! `sediment_trap` models the trap of a laboratory flume: every grain whose centre
//! enters a box is taken out of the simulation and counted, as the sand caught in the
//! trap would be weighed. Its scene section is
//!
//! ```ron
//! effects: [..., "sediment_trap"],
//! parameters: {
//!     "sediment_trap": (min_m: (1.10, -0.10), max_m: (1.22, 0.0)),
//! },
//! ```
//!
//! and it adds the metrics column `n_trapped_total`. To use it, register it beside the
//! built-in effects ([`registry`]) and run scenes through the engine as usual; the
//! binary of this crate is `scour run` with the trap registered.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

use scour::plugin::{EffectParameters, ParameterSection};
use scour::prelude::*;
use scour_systems::components::Phase;
use scour_systems::particles::ParticleBuffers;

/// `parameters: {"sediment_trap": (...)}`: the trap, an axis-aligned box.
#[derive(Resource, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrapParameters {
    /// Lower-left corner of the trap (m).
    pub min_m: (f64, f64),
    /// Upper-right corner of the trap (m).
    pub max_m: (f64, f64),
}

impl Default for TrapParameters {
    /// An empty trap: a scene must say where its trap is.
    fn default() -> Self {
        Self {
            min_m: (0.0, 0.0),
            max_m: (0.0, 0.0),
        }
    }
}

impl EffectParameters for TrapParameters {
    fn validate(&self) -> Result<(), (&'static str, String)> {
        let finite = [self.min_m.0, self.min_m.1, self.max_m.0, self.max_m.1]
            .iter()
            .all(|x| x.is_finite());
        if !finite || self.max_m.0 <= self.min_m.0 || self.max_m.1 <= self.min_m.1 {
            return Err((
                "max_m",
                format!(
                    "the trap needs max_m > min_m in x and y, got min_m {:?}, max_m {:?}",
                    self.min_m, self.max_m
                ),
            ));
        }
        Ok(())
    }
}

impl TrapParameters {
    /// Whether `(x, y)` lies in the trap.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.min_m.0..=self.max_m.0).contains(&x) && (self.min_m.1..=self.max_m.1).contains(&y)
    }
}

/// Grains caught so far: run state, saved by checkpoints.
#[derive(Resource, Default, Debug, Serialize, Deserialize)]
pub struct TrappedGrains(pub u64);

/// System, integration stage: removes the grains inside the trap (the engine despawns
/// them at the end of the step and gathers the particles anew at the next) and counts
/// them.
pub fn trap_grains(
    mut particles: ResMut<ParticleBuffers>,
    trap: Res<TrapParameters>,
    mut trapped: ResMut<TrappedGrains>,
) {
    for i in 0..particles.len() {
        let x = particles.position[i];
        if particles.phase[i] == Phase::Solid && trap.contains(x.x, x.y) {
            particles.remove_at_step_end(i);
            trapped.0 += 1;
        }
    }
}

/// System, measure stage: the `n_trapped_total` column.
pub fn measure_trap(trapped: Res<TrappedGrains>, mut metrics: ResMut<Metrics>) {
    metrics.set("n_trapped_total", trapped.0 as f64);
}

/// The `sediment_trap` effect.
pub struct SedimentTrap;

impl Plugin for SedimentTrap {
    fn effect(&self) -> &'static str {
        "sediment_trap"
    }
    fn summary(&self) -> &'static str {
        "example plug-in: removes and counts the grains entering a box"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["dem_contacts"]
    }
    fn parameters(&self) -> Option<ParameterSection> {
        Some(ParameterSection::of::<TrapParameters>())
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.count(Phase::Solid) == 0 {
            return Err("effect `sediment_trap` needs sand grains to trap".into());
        }
        if !scene.scene.parameters.contains_key(self.effect()) {
            return Err("effect `sediment_trap` needs its box: add \
                 `parameters: {\"sediment_trap\": (min_m: (x, y), max_m: (x, y))}`"
                .into());
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let trap: TrapParameters = builder.parameters();
        builder.world.insert_resource(trap);
        builder.world.insert_resource(TrappedGrains::default());
        // The count changes during the run: a resumed run must get it back.
        builder
            .checkpoint::<TrappedGrains>()
            .add_metric("n_trapped_total");
        builder
            .add_systems(Stage::Integrate, trap_grains)
            .add_systems(Stage::Measure, measure_trap);
    }
}

/// The built-in effects and `sediment_trap`.
pub fn registry() -> Registry {
    let mut registry = Registry::with_builtin_effects();
    registry.register(SedimentTrap);
    registry
}
