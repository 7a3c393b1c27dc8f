//! The `redeposition` plug-in and the typed `parameters` sections of plug-ins.
//!
//! - a released grain dropped on a bed under still water re-joins the bed once it has
//!   rested there for the dwell time, displacing the water in its place; without the
//!   effect it stays released;
//! - in weir Case 1 no grain changes state (bound ↔ released) more than a few times;
//! - a section with an unknown field, a wrong type or an out-of-range value, a section
//!   for an effect the scene does not list, and an effect without the effect it
//!   requires are all refused before the run, naming the field (and the line).

mod common;

use common::{scene, simulate, state_hash, with_threads};
use scour::prelude::*;

/// The bed under still water, without settling, with one released grain held 2 cm
/// above its surface, and the effects `extra` added.
fn grain_over_the_bed(extra: &[&str]) -> SceneSource {
    let mut source = scene("scenes/bed_still_water.ron");
    source.scene.settling = None;
    source.scene.grains.push(scour::scene::Grain {
        at: (0.15, 0.02),
        velocity_m_s: (0.0, 0.0),
        angular_velocity_rad_s: 0.0,
        bed_bound: false,
    });
    source
        .scene
        .effects
        .extend(extra.iter().map(|e| e.to_string()));
    source
}

#[test]
fn a_grain_dropped_on_a_bed_in_still_water_rebinds_only_with_redeposition() {
    let run = |extra: &[&str]| {
        let source = grain_over_the_bed(extra);
        let (_, series) = with_threads(2, || simulate(source, 0.8));
        series
    };
    let with = run(&["redeposition"]);
    let without = run(&[]);
    let bed = with.column("n_bed_bound");
    let grains = *with.column("n_solid").last().unwrap();
    println!(
        "bed-bound grains of {grains}: {} at the start, {} at 0.8 s with redeposition, {} without",
        bed[0],
        bed.last().unwrap(),
        without.column("n_bed_bound").last().unwrap()
    );
    assert_eq!(bed[0], grains - 1.0, "the dropped grain starts released");
    assert_eq!(
        *bed.last().unwrap(),
        grains,
        "the dropped grain did not re-join the bed"
    );
    assert_eq!(*with.column("n_redeposited_total").last().unwrap(), 1.0);
    // It displaces the water in its place: removed, and counted in the balance.
    let displaced = *with.column("n_displaced_total").last().unwrap();
    let fluid = with.column("n_fluid");
    println!("water particles displaced: {displaced}");
    assert!((1.0..=2.0).contains(&displaced), "{displaced} displaced");
    assert_eq!(*fluid.last().unwrap(), fluid[0] - displaced);
    assert_eq!(*with.column("max_state_changes").last().unwrap(), 1.0);
    assert_eq!(*with.column("n_released_total").last().unwrap(), 0.0);
    // It falls (about 0.2 m/s in water, 1.3 cm) and must rest for the dwell (0.05 s):
    // not re-bound in mid-water during the first 0.05 s.
    assert_eq!(bed[1], grains - 1.0, "re-bound before it reached the bed");
    assert_eq!(
        *without.column("n_bed_bound").last().unwrap(),
        grains - 1.0,
        "without redeposition the grain must stay released"
    );
}

/// Two released grains at rest at the bottom of a V of walls (slopes 0.4), each
/// touching one wall and the other grain: by bed contacts alone (bed-bound grains
/// and walls) each has one of the two it needs and neither re-joins the bed; with
/// `count_resting_grains` the other grain, at rest, counts, and both re-join it
/// once they have rested for the dwell time.
#[test]
fn grains_resting_on_one_another_rejoin_only_when_resting_grains_count() {
    let run = |count: bool| {
        let mut source =
            common::grains::floor_scene(scour_systems::real::Vector::new(0.0, -9.81), 0.0);
        source.scene.walls[0].points = vec![(-0.2, 0.08), (0.0, 0.0), (0.2, 0.08)];
        source.scene.domain.min_m = (-0.1, 0.0);
        source.scene.domain.max_m = (0.1, 0.1);
        // Touching each other and, 0.1 mm up, their walls: d/2 from a slope of 0.4.
        let (r, y) = (0.0025, 0.0025 * 1.16f64.sqrt() + 0.4 * 0.0025 + 1e-4);
        source.scene.grains = vec![
            common::grains::moving_grain((-r, y), (0.0, 0.0)),
            common::grains::moving_grain((r, y), (0.0, 0.0)),
        ];
        source
            .scene
            .effects
            .extend(["bed_release".into(), "redeposition".into()]);
        source.scene.parameters.insert(
            "redeposition".into(),
            ron::from_str(&format!("(count_resting_grains: {count})")).unwrap(),
        );
        let (_, series) = simulate(source, 0.3);
        (
            *series.column("n_redeposited_total").last().unwrap(),
            *series.column("n_bed_bound").last().unwrap(),
        )
    };
    let (without, _) = run(false);
    let (with, bound) = run(true);
    println!("re-deposited: {without} by bed contacts alone, {with} with resting grains counted");
    assert_eq!(
        without, 0.0,
        "a grain with one wall contact re-joined the bed"
    );
    assert_eq!((with, bound), (2.0, 2.0));
}

/// The water's Verlet lists leave out the grains that it ignores; a grain that
/// re-joins the bed must be listed again at once (the gather forces a rebuild). With
/// the lists off, the same run gives the same state to the bit.
#[test]
fn a_grain_rejoining_the_bed_is_seen_as_with_the_cell_scan() {
    let [listed, scanned] = [true, false].map(|lists| {
        let mut source = grain_over_the_bed(&["redeposition"]);
        source.scene.numerics.neighbor_lists = lists;
        with_threads(2, || {
            let (mut simulation, series) = simulate(source, 0.3);
            let redeposited = *series.column("n_redeposited_total").last().unwrap();
            assert_eq!(redeposited, 1.0, "the grain re-joined the bed by 0.3 s");
            state_hash(&mut simulation)
        })
    });
    assert_eq!(
        listed, scanned,
        "lists {listed:#018x}, cell scan {scanned:#018x}"
    );
}

#[test]
fn weir_case1_grains_change_state_only_a_few_times() {
    let mut source = scene("scenes/weir_case1.ron");
    source.scene.effects.push("redeposition".into());
    let (_, series) = with_threads(2, || simulate(source, 0.6));
    let redeposited = *series.column("n_redeposited_total").last().unwrap();
    let released = *series.column("n_released_total").last().unwrap();
    let flicker = *series.column("max_state_changes").last().unwrap();
    println!(
        "weir Case 1, 0.6 s: {released} releases, {redeposited} re-depositions, at most {flicker} state changes of one grain"
    );
    assert!(released > 10.0, "the jet erodes the bed");
    assert!(
        flicker <= 4.0,
        "a grain changed state {flicker} times in 0.6 s: it flickers"
    );
}

/// The bed scene with `section` as its `parameters` map and redeposition listed.
fn with_parameters(section: &str) -> Result<Simulation, BuildError> {
    let mut text = std::fs::read_to_string(common::repo_path("scenes/bed_still_water.ron"))
        .unwrap()
        .replacen("\"recorder\",", "\"recorder\", \"redeposition\",", 1);
    let end = text.rfind(')').unwrap();
    text.insert_str(end, &format!("    parameters: {section},\n"));
    let path = std::path::Path::new("edited_bed.ron");
    let source = SceneSource::parse(path, text)?;
    Simulation::new(source, &Registry::with_builtin_effects())
}

fn refusal(section: &str) -> String {
    match with_parameters(section) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("`{section}` was accepted"),
    }
}

#[test]
fn a_valid_section_sets_the_parameters() {
    let simulation =
        with_parameters("{\"redeposition\": (dwell_time_s: 0.2, min_bed_contacts: 3)}").unwrap();
    let state = simulation
        .world()
        .resource::<scour_systems::coupling::redeposition::Redeposition>();
    assert_eq!(state.criterion.dwell_time, 0.2);
    assert_eq!(state.criterion.min_bed_contacts, 3);
    assert_eq!(state.criterion.rest_speed, 0.02, "default kept");
}

#[test]
fn bad_sections_are_refused_with_the_field_and_line() {
    let message = refusal("{\"redeposition\": (dwell_tme_s: 0.2)}");
    assert!(
        message.contains("edited_bed.ron:")
            && message.contains("parameters.redeposition.dwell_tme_s"),
        "{message}"
    );
    let message = refusal("{\"redeposition\": (dwell_time_s: \"long\")}");
    assert!(
        message.contains("parameters.redeposition") && message.contains("string"),
        "{message}"
    );
    let message = refusal("{\"redeposition\": (min_bed_contacts: 0)}");
    assert!(
        message.contains("parameters.redeposition.min_bed_contacts")
            && message.contains("at least 1"),
        "{message}"
    );
    let message = refusal("{\"lift\": (coefficient: 0.3)}");
    assert!(message.contains("takes no parameters"), "{message}");
    let message = refusal("{\"warp_drive\": ()}");
    assert!(
        message.contains("no effect `warp_drive`") && message.contains("known effects"),
        "{message}"
    );
}

#[test]
fn a_section_for_an_unlisted_effect_and_a_missing_requirement_are_refused() {
    let mut source = scene("scenes/bed_still_water.ron");
    source.scene.parameters.insert(
        "redeposition".into(),
        ron::from_str("(dwell_time_s: 0.1)").unwrap(),
    );
    let message = Simulation::new(source, &Registry::with_builtin_effects())
        .err()
        .expect("refused")
        .to_string();
    assert!(message.contains("does not list"), "{message}");

    let mut source = scene("scenes/bed_still_water.ron");
    source.scene.effects.retain(|e| e != "bed_release");
    source.scene.effects.push("redeposition".into());
    let message = Simulation::new(source, &Registry::with_builtin_effects())
        .err()
        .expect("refused")
        .to_string();
    assert!(
        message.contains("requires the effect `bed_release`"),
        "{message}"
    );
}

#[test]
fn set_reaches_a_parameter_section() {
    let mut source = scene("scenes/bed_still_water.ron");
    source.scene.effects.push("redeposition".into());
    source.scene.parameters.insert(
        "redeposition".into(),
        ron::from_str("(dwell_time_s: 0.1)").unwrap(),
    );
    source
        .apply_overrides(&["parameters.redeposition.dwell_time_s=0.3".into()])
        .unwrap();
    let simulation = Simulation::new(source, &Registry::with_builtin_effects()).unwrap();
    let state = simulation
        .world()
        .resource::<scour_systems::coupling::redeposition::Redeposition>();
    assert_eq!(state.criterion.dwell_time, 0.3);
}

/// A mobile bed in a periodic channel keeps its water: the grains that re-join the
/// bed lift the water they displace to the free surface instead of removing it
/// (`scenes/bedload.ron` without rolling resistance at S = 0.02; before, it lost
/// half its water in 20 s and its depth with it). Stepped without the scene's
/// settling, its loose top layer falls onto the bed at the start, and the grains
/// that land re-join it: some 70 displacements in 1.5 s. Every output has the
/// starting count of water particles, and the depth stays within a spacing of its
/// start.
#[test]
fn a_mobile_bed_in_a_periodic_channel_keeps_its_water() {
    let mut source = scene("scenes/bedload.ron");
    source.scene.parameters.insert(
        "rolling_resistance".into(),
        ron::from_str("(coefficient: 0.0)").unwrap(),
    );
    source
        .apply_overrides(&[
            "gravity_m_s2.0=0.1962".into(),
            "gravity_m_s2.1=-9.808038".into(),
        ])
        .unwrap();
    let (_, series) = with_threads(2, || simulate(source, 1.5));
    let water = series.column("n_fluid");
    let displaced = series.column("n_displaced_total");
    let depth = series.column("flow_depth_m");
    println!(
        "water particles {} .. {}, displaced {}, depth {:.4} .. {:.4} m",
        water[0],
        water.last().unwrap(),
        displaced.last().unwrap(),
        depth[0],
        depth.last().unwrap()
    );
    assert!(
        *displaced.last().unwrap() >= 5.0,
        "too few re-depositions to show anything: {displaced:?}"
    );
    assert!(water.iter().all(|&n| n == water[0]), "{water:?}");
    assert!(
        (depth.last().unwrap() - depth[0]).abs() < 0.005,
        "{depth:?}"
    );
}
