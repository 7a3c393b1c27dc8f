//! The example plug-in, used as a researcher would: registered beside the built-in
//! effects, configured by its scene section, changing a result.
//!
//! The sand column of `scenes/sand_pile.ron` collapses and spreads over the floor. A
//! trap on the floor to the right catches the grains that reach it: the grain count
//! falls by exactly the number trapped, a trap farther out catches fewer, and without
//! the effect no grain is lost.

use std::path::PathBuf;
use std::process::Command;

use scour::prelude::*;
use scour_sediment_trap::registry;

fn sand_pile(trap: Option<&str>) -> SceneSource {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes/sand_pile.ron");
    let mut source = SceneSource::load(&path).unwrap();
    if let Some(trap) = trap {
        source.scene.effects.push("sediment_trap".into());
        source
            .scene
            .parameters
            .insert("sediment_trap".into(), ron::from_str(trap).unwrap());
    }
    source
}

/// Grains at the end, and grains trapped, after 0.6 s (the column holds 323).
fn run(trap: Option<&str>) -> (f64, f64) {
    let mut simulation = Simulation::new(sand_pile(trap), &registry()).unwrap();
    let series = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| scour::series::simulate(&mut simulation, 0.6));
    let solid = series.column("n_solid");
    let trapped = if trap.is_some() {
        *series.column("n_trapped_total").last().unwrap()
    } else {
        0.0
    };
    assert_eq!(solid[0], 323.0, "the column of the scene");
    (*solid.last().unwrap(), trapped)
}

#[test]
fn the_trap_removes_and_counts_the_grains_that_reach_it() {
    let (free, _) = run(None);
    let (near_left, near) = run(Some("(min_m: (0.04, 0.0), max_m: (0.25, 0.02))"));
    let (far_left, far) = run(Some("(min_m: (0.07, 0.0), max_m: (0.25, 0.02))"));
    println!(
        "grains left: {free} without trap; {near_left} ({near} trapped) with the trap at 4 cm, {far_left} ({far} trapped) at 7 cm"
    );
    assert_eq!(free, 323.0, "without the trap no grain is lost");
    assert!(near > 0.0, "the spreading pile reaches a trap 4 cm out");
    assert_eq!(near_left + near, 323.0, "trapped grains are removed");
    assert_eq!(far_left + far, 323.0);
    assert!(
        far < near,
        "a trap farther out catches fewer: {far} vs {near}"
    );
}

#[test]
fn the_binary_checks_the_section_and_refuses_a_bad_one() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("sediment_trap_cli");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes/sand_pile.ron"),
    )
    .unwrap();
    let with_trap = |section: &str| {
        let edited = text
            .replacen(
                "effects: [\"gravity\", \"dem_contacts\"],",
                &format!(
                    "effects: [\"gravity\", \"dem_contacts\", \"sediment_trap\"],\n    parameters: {{\"sediment_trap\": {section}}},"
                ),
                1,
            );
        assert_ne!(edited, text);
        let path = dir.join("trap.ron");
        std::fs::write(&path, edited).unwrap();
        Command::new(env!("CARGO_BIN_EXE_scour-sediment-trap"))
            .arg("check")
            .arg(&path)
            .output()
            .unwrap()
    };
    let good = with_trap("(min_m: (0.04, 0.0), max_m: (0.25, 0.02))");
    let stdout = String::from_utf8_lossy(&good.stdout);
    assert!(
        good.status.success(),
        "{}",
        String::from_utf8_lossy(&good.stderr)
    );
    assert!(
        stdout.contains("parameters of sediment_trap: (min_m:(0.04,0.0),max_m:(0.25,0.02))")
            && stdout.contains("step: trap_grains"),
        "{stdout}"
    );
    let bad = with_trap("(min_m: (0.04, 0.0), max_m: (0.02, 0.02))");
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("trap.ron:") && stderr.contains("parameters.sediment_trap.max_m"),
        "{stderr}"
    );
}
