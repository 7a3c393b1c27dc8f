//! Regression hash of the state: the dam break after 2 000 steps, hashed bit for bit
//! (FNV-1a over every particle's id, position and velocity in id order) against a
//! stored value. Any change of the numbers fails here.

mod common;

use common::{scene, state_hash, with_threads};
use scour::prelude::*;

/// Update this, deliberately, when the physics changes on purpose: run
/// `cargo test --release --test determinism -- --nocapture` and copy the hash it
/// prints, saying in the commit message why the numbers changed.
const EXPECTED_HASH: u64 = 0x5e94438e80beb637;

#[test]
fn dam_break_state_after_2000_steps_matches_the_stored_hash() {
    for threads in [1, 2] {
        let hash = with_threads(threads, || {
            let mut simulation =
                Simulation::new(scene("scenes/dam_break.ron"), &Registry::default()).unwrap();
            for _ in 0..2000 {
                simulation.step();
            }
            state_hash(&mut simulation)
        });
        println!("state hash with {threads} thread(s): {hash:#018x}");
        assert_eq!(
            hash, EXPECTED_HASH,
            "the dam-break state changed ({threads} thread(s)): if the physics changed on purpose, set \
             EXPECTED_HASH in tests/determinism.rs to {hash:#018x} and say why in the commit"
        );
    }
}

/// The Verlet lists are a cache of the cell scan: with them off, the same 2 000 steps
/// give the same state to the bit.
#[test]
fn verlet_lists_do_not_change_the_numbers() {
    let hash = with_threads(2, || {
        let mut source = scene("scenes/dam_break.ron");
        source
            .apply_overrides(&["numerics.neighbor_lists=false".to_string()])
            .unwrap();
        let mut simulation = Simulation::new(source, &Registry::default()).unwrap();
        for _ in 0..2000 {
            simulation.step();
        }
        let builds = simulation
            .world()
            .resource::<scour_systems::neighbors::NeighborGrid>()
            .builds;
        assert!(
            builds > 10,
            "the run re-sorts often enough to test the lists: {builds}"
        );
        state_hash(&mut simulation)
    });
    assert_eq!(hash, EXPECTED_HASH, "cell scan without lists: {hash:#018x}");
}

/// Where no system of the step touches the particle components, they follow the
/// buffers only when the World is looked at: the same 2 000 steps, with an edit of
/// the components half-way, give the same state to the bit as with the components
/// written back and gathered at every step.
#[test]
fn syncing_the_components_only_when_observed_does_not_change_the_numbers() {
    use scour_systems::components::{ParticleId, Velocity};
    let run = |every_step: bool| {
        with_threads(2, || {
            let mut simulation =
                Simulation::new(scene("scenes/dam_break.ron"), &Registry::default()).unwrap();
            assert_eq!(
                simulation.per_step_sync(),
                None,
                "no system of the dam break needs its components every step"
            );
            if every_step {
                simulation.sync_every_step();
            }
            for step in 0..2000 {
                if step == 1000 {
                    // A kick between steps, as a researcher's script would give it.
                    let world = simulation.world_mut();
                    for (id, mut velocity) in world
                        .query::<(&ParticleId, &mut Velocity)>()
                        .iter_mut(world)
                    {
                        if id.0 % 97 == 0 {
                            velocity.0.x += 0.01;
                        }
                    }
                }
                simulation.step();
            }
            state_hash(&mut simulation)
        })
    };
    let (lazy, every_step) = (run(false), run(true));
    assert_eq!(lazy, every_step, "{lazy:#018x} against {every_step:#018x}");
    assert_ne!(lazy, EXPECTED_HASH, "the kick changed the state");
}
