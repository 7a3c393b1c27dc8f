//! A simulation: the `World` of particle entities and the schedules that advance it.

use bevy_ecs::prelude::*;

use crate::error::SceneError;
use crate::metrics::Metrics;
use crate::plugin::{Registry, SceneContext, SimulationBuilder, check_effects};
use crate::run_info::{OutputDirectory, RunOutcome, SceneResource, SettlingReport};
use crate::scene::SceneSource;
use crate::schedule::{ScheduleKind, new_schedule};
use crate::setup::{
    InitialParticle, InitialParticles, effect_invalid, generate_particles, validate,
};
use scour_systems::clock::StepClock;
use scour_systems::components::{BedBound, ParticleBundle, Phase, Velocity};
use scour_systems::dem::{
    AngularVelocity, DemState, SETTLED_WATER_CLEARANCE, max_grain_speed, water_overlapping_grains,
};
use scour_systems::health::{Diagnosis, Instability};
use scour_systems::neighbors::{NeighborGrid, refresh_neighbor_grid};
use scour_systems::particles::{
    ComponentSync, ParticleBuffers, gather_particles, scatter_particles, sync_components,
};
use scour_systems::time_step::TimeStepControl;

/// Why a simulation could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The scene is invalid: the user's to fix.
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// The plug-ins' systems do not form a valid schedule (for instance two unordered
    /// systems writing the same data): a plug-in bug.
    #[error("the systems of the enabled effects do not form a valid schedule: {0}")]
    Schedule(String),
}

impl Drop for Simulation {
    fn drop(&mut self) {
        let outcome = RunOutcome {
            status: "interrupted".into(),
            steps: self.steps(),
            time_s: self.time_s(),
            diagnosis: Some("the simulation was dropped before the run finished".into()),
        };
        self.finish(outcome);
    }
}

/// A scene turned into particles and systems, ready to step.
pub struct Simulation {
    world: World,
    prepare: Schedule,
    step: Schedule,
    observe: Schedule,
    settle: Schedule,
    finish: Schedule,
    finished: bool,
    source: SceneSource,
    initial_counts: [usize; 4],
    /// The system for whose sake the particle components follow every step, if any.
    per_step_sync: Option<String>,
}

impl Simulation {
    /// Validates the scene, generates its particles, and builds the schedules of the
    /// core and of the scene's effects (in the scene's order).
    pub fn new(source: SceneSource, registry: &Registry) -> Result<Self, BuildError> {
        validate(&source)?;
        check_effects(&source, registry)?;
        let particles = generate_particles(&source)?;
        let context = SceneContext {
            scene: &source.scene,
            particles: &particles,
        };
        for (k, effect) in source.scene.effects.iter().enumerate() {
            let plugin = registry.get(effect).expect("validated");
            plugin
                .check(&context)
                .map_err(|m| effect_invalid(&source, k, m))?;
        }
        let mut world = World::new();
        world.insert_resource(crate::profile::SystemTimes::default());
        world.insert_resource(Metrics::default());
        world.insert_resource(crate::checkpoint::CheckpointRegistry::default());
        world.insert_resource(crate::outputs::TextOutputs::default());
        world.insert_resource(RunOutcome::default());
        world.insert_resource(SceneResource {
            scene: Box::new(source.scene.clone()),
            file_name: source
                .path
                .file_name()
                .map_or("scene.ron".into(), |n| n.to_string_lossy().into_owned()),
            text: source.text.clone(),
        });
        // A resource is an entity in bevy 0.20, and its component's sparse set is as
        // long as the largest entity index it holds: each resource that the plugins
        // insert after N particles held 4 N bytes (68 bytes per particle in
        // all). Indices freed once the particles are spawned go to those resources.
        let placeholders: Vec<Entity> = (0..RESOURCE_ENTITY_SLOTS)
            .map(|_| world.spawn_empty().id())
            .collect();
        spawn_particles(&mut world, &particles);
        for entity in placeholders {
            world.despawn(entity);
        }
        let initial_counts = Phase::ALL.map(|p| particles.count(p));
        // The generated particles now live in the World: free them before the
        // buffers and the grid are built, which is when the heap peaks.
        drop(particles);
        let mut prepare = new_schedule(ScheduleKind::Prepare);
        let mut step = new_schedule(ScheduleKind::Step);
        let mut observe = new_schedule(ScheduleKind::Observe);
        let mut settle = new_schedule(ScheduleKind::Settle);
        let mut finish = new_schedule(ScheduleKind::Finish);
        {
            let mut builder = SimulationBuilder {
                world: &mut world,
                scene: &source.scene,
                prepare: &mut prepare,
                step: &mut step,
                observe: &mut observe,
                settle: &mut settle,
                finish: &mut finish,
                output_slots: [0, 0],
                effect: "",
            };
            for plugin in registry.core() {
                plugin.build(&mut builder);
            }
            for effect in &source.scene.effects {
                let plugin = registry.get(effect).expect("validated");
                builder.effect = plugin.effect();
                plugin.build(&mut builder);
            }
        }
        crate::profile::add_stamps(&mut step, &mut observe);
        for schedule in [
            &mut prepare,
            &mut step,
            &mut observe,
            &mut settle,
            &mut finish,
        ] {
            if let Err(e) = schedule.initialize(&mut world) {
                return Err(BuildError::Schedule(e.to_string(schedule.graph(), &world)));
            }
        }
        let per_step_sync =
            system_accessing_particle_components(&world, [&step, &settle], &observe);
        world.resource_mut::<ComponentSync>().every_step = per_step_sync.is_some();
        prepare.run(&mut world);
        Ok(Self {
            world,
            prepare,
            step,
            observe,
            settle,
            finish,
            finished: false,
            source,
            initial_counts,
            per_step_sync,
        })
    }

    /// Runs the scene's settling (gravity and DEM only) until no grain moves faster
    /// than its rest speed (checked after a tenth of the allowed time) or its time is up; `report` is called now and then with the
    /// settling time (s) and the largest grain speed (m/s). Simulated time does not
    /// advance. `None` when the scene asks for no settling.
    pub fn settle(&mut self, mut report: impl FnMut(f64, f64)) -> Option<SettlingReport> {
        let settling = self.source.scene.settling.clone()?;
        let dt = self.source.scene.numerics.time_step_s;
        let max_steps = (settling.max_time_s / dt).ceil() as u64;
        // Grains generated at rest pass the rest test before gravity has loaded the
        // packing: settle for at least a tenth of the allowed time.
        let min_steps = max_steps / 10;
        let mut steps = 0;
        let mut speed = self.max_grain_speed();
        while steps < max_steps {
            self.world.resource_mut::<StepClock>().dt_s = dt;
            self.settle.run(&mut self.world);
            steps += 1;
            speed = self.max_grain_speed();
            if steps >= min_steps && speed < settling.rest_speed_m_s {
                break;
            }
            if steps.is_multiple_of(256) {
                report(steps as f64 * dt, speed);
            }
        }
        report(steps as f64 * dt, speed);
        let displaced_water = self.displace_water_in_grains();
        Some(SettlingReport {
            time_s: steps as f64 * dt,
            steps,
            max_grain_speed_m_s: speed,
            at_rest: speed < settling.rest_speed_m_s,
            displaced_water,
        })
    }

    /// Removes the water that the grains settled into (the water is held still while
    /// they settle): particles closer to a grain centre than
    /// [`SETTLED_WATER_CLEARANCE`] `(d + l0)/2`, closer than any generated pair. Left
    /// there, each would start the run inside a wall, thrown out at metres per second.
    /// Returns how many; the initial counts are those after the removal.
    fn displace_water_in_grains(&mut self) -> usize {
        let Some(sand) = &self.source.scene.materials.sand else {
            return 0;
        };
        if !self.world.contains_resource::<DemState>() {
            return 0;
        }
        let l0 = self.source.scene.numerics.particle_spacing_m;
        let clearance = SETTLED_WATER_CLEARANCE * 0.5 * (sand.diameter_m + l0);
        let entities = self
            .world
            .resource_scope(|world, mut neighbors: Mut<NeighborGrid>| {
                world.resource_scope(|world, mut dem: Mut<DemState>| {
                    let mut particles = world.resource_mut::<ParticleBuffers>();
                    refresh_neighbor_grid(&mut particles, &mut neighbors);
                    dem.follow_grid(&particles, &neighbors);
                    water_overlapping_grains(&particles, &neighbors, &dem, clearance)
                        .into_iter()
                        .map(|j| particles.entity[j])
                        .collect::<Vec<_>>()
                })
            });
        for &entity in &entities {
            self.world.despawn(entity);
        }
        self.world.resource_mut::<ComponentSync>().edited = true;
        if !entities.is_empty() {
            self.prepare.run(&mut self.world);
            self.initial_counts[Phase::Fluid as usize] -= entities.len();
        }
        entities.len()
    }

    /// Sends the outputs to `directory` (the recorder writes there).
    pub fn set_output_directory(&mut self, directory: std::path::PathBuf) {
        self.world.insert_resource(OutputDirectory(directory));
    }

    /// Ends the run: runs the finish schedule once with `outcome` (recordings are
    /// finished). Later calls do nothing; dropping an unfinished simulation finishes
    /// it as `interrupted`.
    pub fn finish(&mut self, outcome: RunOutcome) {
        if std::mem::replace(&mut self.finished, true) {
            return;
        }
        sync_components(&mut self.world);
        self.world.insert_resource(outcome);
        self.finish.run(&mut self.world);
    }

    /// Largest grain speed (m/s), 0 without grains.
    pub fn max_grain_speed(&self) -> f64 {
        match self.world.get_resource::<DemState>() {
            Some(dem) => max_grain_speed(self.world.resource::<ParticleBuffers>(), dem),
            None => 0.0,
        }
    }

    /// Advances one time step.
    pub fn step(&mut self) {
        let adaptive = self
            .world
            .get_resource::<TimeStepControl>()
            .map(|c| c.next_dt);
        let dt = adaptive.unwrap_or(self.source.scene.numerics.time_step_s);
        {
            let mut clock = self.world.resource_mut::<StepClock>();
            clock.dt_s = dt;
            if adaptive.is_none() {
                clock.time_s = clock.step as f64 * dt;
            }
        }
        self.step.run(&mut self.world);
        let mut clock = self.world.resource_mut::<StepClock>();
        clock.step += 1;
        // A fixed step takes the time from the step count, not by accumulation: no
        // drift over 400 000 steps. An adaptive one accumulates.
        clock.time_s = match adaptive {
            None => clock.step as f64 * dt,
            Some(_) => clock.time_s + dt,
        };
    }

    /// Whether the time step adapts (effect `adaptive_time_step`).
    pub fn adaptive_time_step(&self) -> bool {
        self.world.contains_resource::<TimeStepControl>()
    }

    /// Runs the measurements and recorders for the current state.
    pub fn observe(&mut self) -> &Metrics {
        sync_components(&mut self.world);
        self.observe.run(&mut self.world);
        self.world.resource::<Metrics>()
    }

    /// The latest metrics row.
    pub fn metrics(&self) -> &Metrics {
        self.world.resource::<Metrics>()
    }

    /// Steps completed.
    pub fn steps(&self) -> u64 {
        self.world.resource::<StepClock>().step
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.world.resource::<StepClock>().time_s
    }

    /// The diagnosis, once a check has found the run unstable.
    pub fn instability(&self) -> Option<&Diagnosis> {
        self.world.resource::<Instability>().0.as_ref()
    }

    /// The scene with its source text.
    pub fn source(&self) -> &SceneSource {
        &self.source
    }

    /// Initial particle counts per phase, in [`Phase::ALL`] order.
    pub fn initial_counts(&self) -> [usize; 4] {
        self.initial_counts
    }

    /// Number of particles now.
    pub fn particle_count(&self) -> usize {
        self.world.resource::<ParticleBuffers>().len()
    }

    /// The world, for inspection. Its resources are current, the particle buffers
    /// among them; its particle components are as of the last sync (observations,
    /// [`Self::world_mut`], [`Self::sync_components`]; every step where
    /// [`Self::per_step_sync`] names a system).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, with its particle components brought up to date, for plug-ins and
    /// tests that edit it between steps: the next step gathers the components again.
    pub fn world_mut(&mut self) -> &mut World {
        sync_components(&mut self.world);
        self.world.resource_mut::<ComponentSync>().edited = true;
        &mut self.world
    }

    /// A resource of the world, to edit; the particle components stay as they are.
    pub fn resource_mut<R: Resource<Mutability = bevy_ecs::component::Mutable>>(
        &mut self,
    ) -> Mut<'_, R> {
        self.world.resource_mut::<R>()
    }

    /// Brings the particle components of [`Self::world`] up to date with the buffers.
    pub fn sync_components(&mut self) {
        sync_components(&mut self.world);
    }

    /// The first system of the step (or of the observations) that accesses particle
    /// components, or may through deferred commands: for its sake the engine writes
    /// them back and gathers them at every step. `None` when every system works on
    /// the buffers, and the components follow only at syncs.
    pub fn per_step_sync(&self) -> Option<&str> {
        self.per_step_sync.as_deref()
    }

    /// Makes the particle components follow the buffers at every step, whatever the
    /// systems access (the same numbers, more copies).
    pub fn sync_every_step(&mut self) {
        self.per_step_sync
            .get_or_insert_with(|| "sync_every_step".into());
        self.world.resource_mut::<ComponentSync>().every_step = true;
    }

    /// Saves the particles and the declared run state (see [`crate::checkpoint`]).
    pub fn snapshot(&mut self) -> anyhow::Result<crate::checkpoint::WorldSnapshot> {
        sync_components(&mut self.world);
        crate::checkpoint::snapshot(&mut self.world)
    }

    /// Puts back a saved state: the next step continues the saved run bit for bit.
    pub fn restore(&mut self, snapshot: &crate::checkpoint::WorldSnapshot) -> anyhow::Result<()> {
        crate::checkpoint::restore(&mut self.world, snapshot)?;
        let mut sync = self.world.resource_mut::<ComponentSync>();
        // The components are the snapshot's, and the next gather copies them.
        sync.behind = false;
        sync.edited = true;
        Ok(())
    }

    /// Times every stage from now on (see [`crate::profile`]).
    pub fn enable_profiling(&mut self) {
        self.world
            .insert_resource(crate::profile::StageTimes::default());
        self.world
            .resource::<crate::profile::SystemTimes>()
            .enable();
    }

    /// Wall time per stage so far, when profiling is on.
    pub fn profile(&self) -> Option<Vec<crate::profile::StageProfile>> {
        self.world
            .get_resource::<crate::profile::StageTimes>()
            .map(crate::profile::profile)
    }

    /// Wall time per system so far, when profiling is on.
    pub fn system_profile(&self) -> Option<Vec<crate::profile::SystemProfile>> {
        self.world.get_resource::<crate::profile::StageTimes>()?;
        // The stamped systems: all but the stage stamps and bevy's sync points.
        let stamped = |schedule: &Schedule| -> Vec<String> {
            schedule
                .systems()
                .expect("initialized in new()")
                .map(|(_, system)| system.name().shortname().to_string())
                .filter(|name| !crate::profile::is_stage_stamp(name) && name != "apply_deferred")
                .collect()
        };
        let names = [stamped(&self.step), stamped(&self.observe)];
        Some(crate::profile::system_profile(
            self.world.resource::<crate::profile::SystemTimes>(),
            names,
        ))
    }

    /// The systems that run, per schedule, in execution order (the profiler's stage
    /// stamps left out).
    pub fn system_names(&self) -> Vec<(ScheduleKind, Vec<String>)> {
        [
            (ScheduleKind::Prepare, &self.prepare),
            (ScheduleKind::Step, &self.step),
            (ScheduleKind::Settle, &self.settle),
            (ScheduleKind::Observe, &self.observe),
            (ScheduleKind::Finish, &self.finish),
        ]
        .into_iter()
        .map(|(kind, schedule)| {
            let names = schedule
                .systems()
                .expect("initialized in new()")
                .map(|(_, system)| system.name().shortname().to_string())
                .filter(|name| !crate::profile::is_stage_stamp(name))
                .collect();
            (kind, names)
        })
        .collect()
    }
}

/// When a run ends and writes its outputs: by step count for a fixed time step
/// (exactly the steps the time asks for, as always), by simulated time for an
/// adaptive one (the first step at or past each output time, and the last).
#[derive(Clone, Copy, Debug)]
pub struct OutputClock {
    fixed: Option<(u64, u64)>,
    end_s: f64,
    interval_s: f64,
    next_output: u64,
}

impl OutputClock {
    /// The clock of a run of `simulation` to `end_s` (s).
    pub fn new(simulation: &Simulation, end_s: f64) -> Self {
        let scene = &simulation.source().scene;
        let dt = scene.numerics.time_step_s;
        let interval_s = scene.output.interval_s;
        let fixed = (!simulation.adaptive_time_step()).then(|| {
            let end_step = (end_s / dt).round() as u64;
            let every = ((interval_s / dt).round() as u64).max(1);
            (end_step, every)
        });
        Self {
            fixed,
            end_s,
            interval_s,
            next_output: (simulation.time_s() / interval_s).floor() as u64 + 1,
        }
    }

    /// The clock of a resumed run: as [`Self::new`], with the adaptive clock's next
    /// output index as saved ([`Self::next_output`]).
    pub fn resumed(simulation: &Simulation, end_s: f64, next_output: u64) -> Self {
        Self {
            next_output,
            ..Self::new(simulation, end_s)
        }
    }

    /// Index of the next output time of an adaptive time step.
    pub fn next_output(&self) -> u64 {
        self.next_output
    }

    /// Whether the run has reached its end.
    pub fn done(&self, simulation: &Simulation) -> bool {
        match self.fixed {
            Some((end_step, _)) => simulation.steps() >= end_step,
            None => simulation.time_s() >= self.end_s * (1.0 - 1e-12),
        }
    }

    /// Whether the step just taken ends at an output time; call once per step.
    pub fn output_due(&mut self, simulation: &Simulation) -> bool {
        match self.fixed {
            Some((end_step, every)) => {
                let steps = simulation.steps();
                steps.is_multiple_of(every) || steps == end_step
            }
            None => {
                let time = simulation.time_s();
                let due = time >= self.next_output as f64 * self.interval_s * (1.0 - 1e-12);
                if due {
                    self.next_output = (time / self.interval_s).floor() as u64 + 1;
                }
                due || self.done(simulation)
            }
        }
    }
}

/// Entity indices below the particles' kept free for the resources that the engine
/// and the scene's effects insert after the particles are spawned: more than they
/// insert.
const RESOURCE_ENTITY_SLOTS: usize = 256;

/// Spawns one entity per initial particle, ids in generation order; grains (generated
/// last) also get an angular velocity, in exact-size batches.
///
/// Bevy's entity metadata (24 bytes an index) grows by doubling as indices are first
/// used, which left up to 35 bytes per particle (at 40 k, 37 at 160 k). So the last
/// particle is spawned first, at the top of the indices that the particles take:
/// the metadata is then allocated once, exactly.
/// The first system, other than the gather and the scatter, for whose sake the particle
/// components must follow the buffers at every step ([`ComponentSync`]): one of
/// `steps` that reads or writes a particle component, has exclusive access to the
/// World, or has deferred commands (which may insert components); or one of
/// `observations` that writes (the World is synced before they run, so that reads
/// are current). `None` when the components may lag between syncs.
fn system_accessing_particle_components(
    world: &World,
    steps: [&Schedule; 2],
    observations: &Schedule,
) -> Option<String> {
    use bevy_ecs::component::ComponentId;
    use bevy_ecs::system::SystemAccess;
    use scour_systems::components::{BufferSlot, ParticleId, Position, Pressure};
    let ids: Vec<ComponentId> = [
        world.component_id::<Position>(),
        world.component_id::<Velocity>(),
        world.component_id::<Pressure>(),
        world.component_id::<BedBound>(),
        world.component_id::<Phase>(),
        world.component_id::<BufferSlot>(),
        world.component_id::<ParticleId>(),
        world.component_id::<AngularVelocity>(),
    ]
    .into_iter()
    .flatten()
    .collect();
    // The sync points that apply deferred commands are exclusive, but only apply
    // those of systems that are judged by their own deferred flag.
    let exempt = [
        IntoSystem::into_system(gather_particles).system_type(),
        IntoSystem::into_system(scatter_particles).system_type(),
        std::any::TypeId::of::<bevy_ecs::schedule::ApplyDeferred>(),
    ];
    let needs = |schedule: &Schedule, reads_count: bool| {
        schedule
            .systems_with_access()
            .expect("the schedules are initialised")
            .map(|(_, system)| system)
            .filter(|system| !exempt.contains(&system.system().system_type()))
            .find(|system| {
                let touches = match system.access() {
                    SystemAccess::None => false,
                    SystemAccess::Exclusive => true,
                    SystemAccess::Shared(set) => {
                        let access = set.combined_access();
                        ids.iter()
                            .any(|&id| access.has_write(id) || (reads_count && access.has_read(id)))
                    }
                };
                touches || system.system().has_deferred()
            })
            .map(|system| system.system().name().to_string())
    };
    steps
        .into_iter()
        .find_map(|schedule| needs(schedule, true))
        .or_else(|| needs(observations, false))
}

fn spawn_particles(world: &mut World, particles: &InitialParticles) {
    let all = &particles.particles;
    let first_grain = all
        .iter()
        .position(|p| p.phase == Phase::Solid)
        .unwrap_or(all.len());
    debug_assert!(all[first_grain..].iter().all(|p| p.phase == Phase::Solid));
    if all.is_empty() {
        return;
    }
    let first = world.entity_allocator().alloc();
    let top = top_entity(world, first, all.len());
    spawn_at(world, first, all, 0);
    let mut rest = 1..all.len();
    if let Some(top) = top {
        spawn_at(world, top, all, all.len() - 1);
        rest.end -= 1;
    }
    world.spawn_batch(
        (rest.start..rest.end.min(first_grain)).map(|id| particle_bundle(id, &all[id])),
    );
    world.spawn_batch((rest.start.max(first_grain)..rest.end).map(|id| {
        (
            particle_bundle(id, &all[id]),
            AngularVelocity(all[id].angular_velocity),
        )
    }));
    if let Some(top) = top {
        // The allocator never handed the top index out: spend it, or it would.
        let spent = world.entity_allocator().alloc();
        assert_eq!(
            spent.index(),
            top.index(),
            "the particles' indices are consecutive"
        );
    }
}

/// The entity at the top of the `count` indices from `first` on, if `first` is the
/// allocator's next fresh index (every index below it spawned, none reused), so
/// that the particles take exactly those indices; `None` otherwise, or for fewer
/// than two particles.
fn top_entity(world: &World, first: Entity, count: usize) -> Option<Entity> {
    let fresh = first.generation() == bevy_ecs::entity::EntityGeneration::FIRST
        && world.entities().count_spawned() == first.index_u32();
    let top = first
        .index_u32()
        .checked_add(u32::try_from(count).ok()?.checked_sub(1)?)?;
    (fresh && count > 1)
        .then(|| bevy_ecs::entity::EntityIndex::from_raw_u32(top))
        .flatten()
        .map(Entity::from_index)
}

/// Spawns particle `id` of `all` at `entity` (allocated, not spawned).
fn spawn_at(world: &mut World, entity: Entity, all: &[InitialParticle], id: usize) {
    let p = &all[id];
    let spawned = if p.phase == Phase::Solid {
        world.spawn_at(
            entity,
            (particle_bundle(id, p), AngularVelocity(p.angular_velocity)),
        )
    } else {
        world.spawn_at(entity, particle_bundle(id, p))
    };
    spawned.expect("an allocated entity can be spawned");
}

/// The components of particle `id`.
fn particle_bundle(id: usize, p: &InitialParticle) -> ParticleBundle {
    let mut bundle = ParticleBundle::at_rest(id as u32, p.phase, p.position);
    bundle.velocity = Velocity(p.velocity);
    bundle.bed_bound = BedBound(p.bed_bound);
    bundle
}
