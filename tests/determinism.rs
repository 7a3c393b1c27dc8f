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
