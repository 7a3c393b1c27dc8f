//! The plug-in API: a researcher's effect is wired like the built-in ones, and a
//! schedule with two unordered writers of the same data is refused at build time.

mod common;

use bevy_ecs::prelude::*;
use common::{scene, simulate, with_threads};
use scour::prelude::*;
use scour_systems::particles::ParticleBuffers;

/// Damps every velocity by a factor per step (an example of a researcher's effect).
struct Damping(f64);

fn damp_velocities(mut particles: ResMut<ParticleBuffers>, factor: Res<DampingFactor>) {
    for u in &mut particles.velocity {
        *u *= factor.0;
    }
}

#[derive(Resource)]
struct DampingFactor(f64);

impl Plugin for Damping {
    fn effect(&self) -> &'static str {
        "damping"
    }
    fn summary(&self) -> &'static str {
        "test: damps velocities"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.world.insert_resource(DampingFactor(self.0));
        builder.add_systems(Stage::Integrate, damp_velocities);
    }
}

#[test]
fn a_registered_plugin_runs_only_when_the_scene_names_it() {
    let mut registry = Registry::with_builtin_effects();
    registry.register(Damping(0.5));
    assert!(registry.known_effects().contains(&"damping"));

    let mut source = scene("scenes/dam_break.ron");
    source.scene.effects.push("damping".into());
    let mut damped = Simulation::new(source, &registry).unwrap();
    let mut free = Simulation::new(scene("scenes/dam_break.ron"), &registry).unwrap();
    for _ in 0..200 {
        damped.step();
        free.step();
    }
    let damped_energy = damped.observe().get("kinetic_energy_j").unwrap();
    let free_energy = free.observe().get("kinetic_energy_j").unwrap();
    assert!(free_energy > 0.0);
    assert!(
        damped_energy < 1e-3 * free_energy,
        "damping did not act: {damped_energy} vs {free_energy}"
    );
}

/// Reads the particle components in the step, and checks them against the buffers.
struct ComponentReader;

/// Positions (bit patterns) of the components and of the buffers that differed after
/// the gather, over all steps.
#[derive(Resource, Default)]
struct StaleComponents(usize);

fn compare_components(
    positions: Query<&scour_systems::components::Position>,
    particles: Res<ParticleBuffers>,
    mut stale: ResMut<StaleComponents>,
) {
    let bits = |x: scour_systems::real::Vector| (x.x.to_bits(), x.y.to_bits());
    let mut components: Vec<_> = positions.iter().map(|x| bits(x.0)).collect();
    let mut buffers: Vec<_> = particles.position.iter().map(|&x| bits(x)).collect();
    components.sort_unstable();
    buffers.sort_unstable();
    stale.0 += components
        .iter()
        .zip(&buffers)
        .filter(|(a, b)| a != b)
        .count();
}

impl Plugin for ComponentReader {
    fn effect(&self) -> &'static str {
        "component_reader"
    }
    fn summary(&self) -> &'static str {
        "test: reads the particle components in the step"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.world.insert_resource(StaleComponents::default());
        builder.add_systems(
            Stage::Gather,
            compare_components.after(scour_systems::particles::gather_particles),
        );
    }
}

/// A system of the step that reads particle components sees them current: for its
/// sake the engine writes them back and gathers them at every step. A plug-in that
/// works on the buffers alone (damping) leaves them to follow at outputs only.
#[test]
fn a_system_that_reads_components_in_the_step_sees_them_current() {
    let mut registry = Registry::with_builtin_effects();
    registry.register(ComponentReader);
    registry.register(Damping(0.999));
    let mut source = scene("scenes/dam_break.ron");
    source.scene.effects.push("damping".into());
    assert_eq!(
        Simulation::new(source.clone(), &registry)
            .unwrap()
            .per_step_sync(),
        None
    );
    source.scene.effects.push("component_reader".into());
    let mut simulation = Simulation::new(source, &registry).unwrap();
    assert!(
        simulation
            .per_step_sync()
            .is_some_and(|system| system.ends_with("compare_components")),
        "{:?}",
        simulation.per_step_sync()
    );
    for _ in 0..50 {
        simulation.step();
    }
    assert_eq!(simulation.world().resource::<StaleComponents>().0, 0);
}

/// A second writer of the particle buffers in the same stage, unordered.
struct Conflicting;

fn also_writes(mut particles: ResMut<ParticleBuffers>) {
    particles.needs_regather |= false;
}

impl Plugin for Conflicting {
    fn effect(&self) -> &'static str {
        "conflicting"
    }
    fn summary(&self) -> &'static str {
        "test: writes the buffers unordered with gravity"
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        builder.add_systems(Stage::BodyForces, also_writes);
    }
}

#[test]
fn schedule_ambiguity_is_a_build_error() {
    let mut registry = Registry::with_builtin_effects();
    registry.register(Conflicting);
    let mut source = scene("scenes/dam_break.ron");
    source.scene.effects.push("conflicting".into());
    match Simulation::new(source, &registry) {
        Err(BuildError::Schedule(message)) => {
            assert!(
                message.contains("also_writes") && message.contains("apply_gravity"),
                "{message}"
            );
        }
        Err(other) => panic!("wrong error: {other}"),
        Ok(_) => panic!("an ambiguous schedule was accepted"),
    }
}

#[test]
fn without_emps_pressure_the_column_falls_freely() {
    // The effect switch: without `emps_pressure` nothing holds the water up, so after
    // 0.1 s every fluid particle falls at g t (symplectic Euler is exact for the speed).
    let mut source = scene("scenes/dam_break.ron");
    source.scene.effects = vec!["gravity".into()];
    let (_, series) = with_threads(1, || simulate(source, 0.1));
    let speed = series.column("max_speed_m_s");
    let expected = 9.81 * 0.1;
    assert!(
        (speed.last().unwrap() - expected).abs() < 1e-6,
        "free fall speed {:?}",
        speed.last()
    );
}

/// The engine's and the effects' resources take entity indices below the particles'
/// (the simulation frees some before the effects build): a resource's component keeps
/// a sparse set as long as the largest entity index it holds, and each one inserted
/// above the particles cost 4 bytes per particle.
#[test]
fn resources_lie_below_the_particles() {
    for name in ["scenes/dam_break.ron", "scenes/weir_case2_redeposition.ron"] {
        let mut simulation = Simulation::new(scene(name), &Registry::default()).unwrap();
        let world = simulation.world_mut();
        let lowest_particle = world
            .query_filtered::<Entity, With<scour_systems::components::ParticleId>>()
            .iter(world)
            .map(Entity::index_u32)
            .min()
            .unwrap();
        let resources: Vec<u32> = world
            .resource_entities()
            .iter()
            .map(|(_, entity)| entity.index_u32())
            .collect();
        assert!(
            resources.len() > 10,
            "{name}: {} resources",
            resources.len()
        );
        let highest = resources.iter().max().unwrap();
        assert!(
            *highest < lowest_particle,
            "{name}: a resource at entity index {highest}, the particles from {lowest_particle}"
        );
    }
}

/// The particles take consecutive entity indices, and bevy's entity metadata ends at
/// the highest: sized once, not grown by doubling (which left up to 35 bytes per
/// particle where 24 are needed). The weir scene spawns grains too, in a table of
/// their own.
#[test]
fn entity_metadata_ends_at_the_particles() {
    for name in ["scenes/dam_break.ron", "scenes/weir_case2_redeposition.ron"] {
        let mut simulation = Simulation::new(scene(name), &Registry::default()).unwrap();
        let world = simulation.world_mut();
        let mut indices: Vec<u32> = world
            .query_filtered::<Entity, With<scour_systems::components::ParticleId>>()
            .iter(world)
            .map(Entity::index_u32)
            .collect();
        indices.sort_unstable();
        let (lowest, highest) = (indices[0], *indices.last().unwrap());
        assert_eq!(
            highest - lowest + 1,
            indices.len() as u32,
            "{name}: consecutive indices"
        );
        assert_eq!(
            world.entities().len(),
            highest + 1,
            "{name}: metadata for {} indices, the highest particle at {highest}",
            world.entities().len()
        );
    }
}
