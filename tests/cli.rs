//! The command line: outputs of `scour run`, the report of `scour check`, and bad
//! scenes refused with exit status 2 and a message that names the file, the line and
//! the field.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{repo_path, scratch_dir};

fn scour(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Writes the dam-break scene with `edit` applied to its text.
fn edited_scene(dir: &Path, name: &str, edit: impl Fn(&str) -> String) -> String {
    let text = std::fs::read_to_string(repo_path("scenes/dam_break.ron")).unwrap();
    let edited = edit(&text);
    assert_ne!(edited, text, "the edit of {name} changed nothing");
    let path = dir.join(format!("{name}.ron"));
    std::fs::write(&path, edited).unwrap();
    path.to_string_lossy().into_owned()
}

/// `check` and `run` both refuse the scene with exit status 2 and every `needle`.
fn assert_refused(path: &str, needles: &[&str]) {
    for command in ["check", "run"] {
        let args: &[&str] = if command == "check" {
            &["check", path]
        } else {
            &["run", "--quiet", path]
        };
        let output = scour(args);
        let message = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{command} {path}: {message}");
        for needle in needles {
            assert!(
                message.contains(needle),
                "{command}: `{needle}` missing from: {message}"
            );
        }
    }
}

/// Regression: the OS error was printed twice (`… (os error 2): … (os error 2)`).
#[test]
fn a_missing_scene_file_is_named_with_the_os_error_once() {
    for command in ["check", "run"] {
        let output = scour(&[command, "scenes/no_such_scene.ron"]);
        let message = stderr(&output);
        assert_eq!(output.status.code(), Some(2), "{command}: {message}");
        assert!(
            message.contains("scenes/no_such_scene.ron: cannot read the scene"),
            "{command}: {message}"
        );
        assert_eq!(
            message.matches("os error 2").count(),
            1,
            "{command}: the OS error once: {message}"
        );
    }
}

#[test]
fn syntax_error_names_file_line_and_column() {
    let dir = scratch_dir("cli_syntax");
    let path = edited_scene(&dir, "syntax", |t| {
        t.replacen("max_m: (0.584, 0.40),", "max_m: (0.584 0.40),", 1)
    });
    assert_refused(&path, &["syntax.ron:8:23", "error"]);
}

#[test]
fn unknown_field_is_refused_with_its_name() {
    let dir = scratch_dir("cli_unknown_field");
    let path = edited_scene(&dir, "unknown", |t| {
        t.replacen(
            "sound_speed_m_s: 30.0,",
            "sound_speed_m_s: 30.0,\n        speed_of_light: 3e8,",
            1,
        )
    });
    assert_refused(&path, &["unknown.ron:", "speed_of_light"]);
}

#[test]
fn negative_spacing_names_the_field_and_line() {
    let dir = scratch_dir("cli_negative");
    let path = edited_scene(&dir, "negative", |t| {
        t.replacen(
            "particle_spacing_m: 0.0073",
            "particle_spacing_m: -0.0073",
            1,
        )
    });
    assert_refused(
        &path,
        &["negative.ron:15", "numerics.particle_spacing_m", "positive"],
    );
}

#[test]
fn courant_number_above_the_bound_is_refused() {
    let dir = scratch_dir("cli_courant");
    let path = edited_scene(&dir, "courant", |t| {
        t.replacen("time_step_s: 2.0e-5", "time_step_s: 1.0e-4", 1)
    });
    assert_refused(
        &path,
        &[
            "courant.ron:16",
            "numerics.time_step_s",
            "Courant number",
            "0.411",
        ],
    );
}

#[test]
fn fluid_region_overlapping_a_wall_is_refused() {
    let dir = scratch_dir("cli_overlap");
    let path = edited_scene(&dir, "overlap", |t| {
        t.replacen(
            "polygon: [(0.0, 0.0), (0.146, 0.0)",
            "polygon: [(0.0, -0.02), (0.146, -0.02)",
            1,
        )
        .replacen("min_m: (0.0, 0.0)", "min_m: (0.0, -0.05)", 1)
    });
    assert_refused(&path, &["fluids.0.polygon", "overlaps wall `tank`"]);
}

#[test]
fn unknown_effect_lists_the_known_ones() {
    let dir = scratch_dir("cli_effect");
    let path = edited_scene(&dir, "effect", |t| {
        t.replacen("\"recorder\"]", "\"recorder\", \"warp_drive\"]", 1)
    });
    assert_refused(
        &path,
        &[
            "effect.ron:",
            "effects.5",
            "unknown effect `warp_drive`",
            "known effects: gravity, viscosity, emps_pressure, corrected_pressure_gradient, dem_contacts, rolling_resistance, recorder, stability_monitor",
        ],
    );
}

#[test]
fn effect_without_what_it_needs_is_refused() {
    let dir = scratch_dir("cli_requirements");
    let path = edited_scene(&dir, "dry", |t| {
        let start = t.find("    fluids: [").unwrap();
        let end = t[start..].find("    ],\n").unwrap() + start + 7;
        format!("{}{}", &t[..start], &t[end..])
    });
    assert_refused(&path, &["effects.0", "needs fluid particles"]);
}

#[test]
fn degenerate_geometry_is_refused() {
    let dir = scratch_dir("cli_degenerate");
    type Case<'a> = (&'a str, &'a dyn Fn(&str) -> String, &'a [&'a str]);
    let cases: [Case; 6] = [
        (
            "zero_length_wall",
            &|t: &str| {
                t.replacen(
                    "(0.0, 0.0), (0.584, 0.0)",
                    "(0.0, 0.0), (0.0, 0.0), (0.584, 0.0)",
                    1,
                )
            },
            &["walls.0.points", "zero length"],
        ),
        (
            "bow_tie",
            &|t: &str| {
                t.replacen(
                    "(0.146, 0.292), (0.0, 0.292)",
                    "(0.0, 0.292), (0.1, 0.2)",
                    1,
                )
            },
            &["fluids.0.polygon", "intersects itself"],
        ),
        (
            "outside",
            &|t: &str| {
                t.replacen(
                    "(0.146, 0.292), (0.0, 0.292)",
                    "(0.146, 0.5), (0.0, 0.5)",
                    1,
                )
            },
            &["fluids.0.polygon", "outside the domain"],
        ),
        (
            "huge_spacing",
            &|t: &str| {
                t.replacen("particle_spacing_m: 0.0073", "particle_spacing_m: 0.5", 1)
                    .replacen("time_step_s: 2.0e-5", "time_step_s: 1.0e-3", 1)
            },
            &["numerics.particle_spacing_m", "larger than half the domain"],
        ),
        (
            "tiny_spacing",
            &|t: &str| {
                t.replacen(
                    "particle_spacing_m: 0.0073",
                    "particle_spacing_m: 0.0000073",
                    1,
                )
                .replacen("time_step_s: 2.0e-5", "time_step_s: 2.0e-8", 1)
            },
            &[
                "numerics.particle_spacing_m",
                "more than numerics.max_particles",
            ],
        ),
        (
            "no_particles",
            &|t: &str| {
                let start = t.find("    walls: [").unwrap();
                let end = t.find("    end_time_s").unwrap();
                format!("{}{}", &t[..start], &t[end..]).replacen(
                    "\"gravity\", \"viscosity\", \"emps_pressure\", ",
                    "",
                    1,
                )
            },
            &["no particles"],
        ),
    ];
    for (name, edit, needles) in cases {
        let path = edited_scene(&dir, name, edit);
        assert_refused(&path, needles);
    }
}

#[test]
fn grains_behind_a_wall_are_refused_and_the_pit_corner_is_not_behind_one() {
    let dir = scratch_dir("cli_grains_behind");
    let weir = repo_path("scenes/weir_case1.ron");
    let text = std::fs::read_to_string(&weir).unwrap();
    let into_the_slope = text.replacen(
        "(0.42, -0.04), (0.42, 0.0)",
        "(0.45, -0.04), (0.45, 0.0)",
        1,
    );
    assert_ne!(into_the_slope, text);
    let path = dir.join("bed_into_the_slope.ron");
    std::fs::write(&path, into_the_slope).unwrap();
    assert_refused(
        path.to_str().unwrap(),
        &["sand_beds.0.polygon", "behind wall `channel`"],
    );
    // Grains of 2.5 mm fill the corner of the pit under the start of the downstream
    // slope, on the open side of the pit wall.
    let output = scour(&[
        "check",
        weir.to_str().unwrap(),
        "--set",
        "materials.sand.diameter_m=0.0025",
        "--set",
        "numerics.particle_spacing_m=0.0025",
        "--set",
        "numerics.time_step_s=2.5e-5",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
}

#[test]
fn bad_overrides_are_refused() {
    let scene = repo_path("scenes/dam_break.ron");
    let scene = scene.to_str().unwrap();
    for (set, needle) in [
        (
            "numerics.particle_spacing=0.004",
            "unknown field `particle_spacing`",
        ),
        ("numerics.particle_spacing_m=fast", "expected a number"),
        (
            "numerics.wall_layers=2.5",
            "expected a non-negative integer",
        ),
        ("numerics", "expected KEY=VALUE"),
        ("probes.3.name=x", "has 1 items"),
    ] {
        let output = scour(&["check", scene, "--set", set]);
        assert_eq!(output.status.code(), Some(2), "--set {set}");
        assert!(
            stderr(&output).contains(needle),
            "--set {set}: {}",
            stderr(&output)
        );
    }
    // A good override takes effect (and is validated like the file).
    let output = scour(&[
        "check",
        scene,
        "--set",
        "numerics.particle_spacing_m=0.00365",
        "--set",
        "numerics.time_step_s=1e-5",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(String::from_utf8_lossy(&output.stdout).contains("fluid 3200"));
}

#[test]
fn check_prints_counts_numbers_effects_and_ordered_systems() {
    let output = scour(&[
        "check",
        repo_path("scenes/hydrostatic.ron").to_str().unwrap(),
    ]);
    assert!(output.status.success());
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("particles: fluid 1200, wall 246, dummy_wall 260, solid 0"),
        "{stdout}"
    );
    assert!(
        stdout.contains("Courant number c*dt/l0 = 0.1700"),
        "{stdout}"
    );
    assert!(stdout.contains("viscous diffusion number"), "{stdout}");
    assert!(
        stdout.contains(
            "\neffects: gravity, viscosity, emps_pressure, stability_monitor, recorder\n"
        ),
        "{stdout}"
    );
    let step: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.trim().strip_prefix("step: "))
        .collect();
    assert_eq!(
        step,
        [
            "gather_particles",
            "update_neighbor_grid",
            "apply_gravity",
            "apply_viscosity",
            "predict_fluid",
            "solve_pressure",
            "check_finite_state",
            "remove_escaped_particles",
            "check_speed_bounds",
            "check_particle_placement",
            "scatter_particles",
            // The scatter's despawns: no system of the step has deferred commands.
            "apply_deferred"
        ]
    );
    assert!(
        stdout.contains("observe (output times): record_frame"),
        "{stdout}"
    );
    assert!(
        stdout.contains("finish (at the end): finish_recording"),
        "{stdout}"
    );
}

#[test]
fn check_shows_only_the_systems_of_listed_effects() {
    let dir = scratch_dir("cli_effects_subset");
    let path = edited_scene(&dir, "gravity_only", |t| {
        t.replacen(
            "effects: [\"gravity\", \"viscosity\", \"emps_pressure\", \"stability_monitor\", \"recorder\"]",
            "effects: [\"gravity\"]",
            1,
        )
    });
    let output = scour(&["check", &path]);
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(stdout.contains("effects: gravity\n"));
    assert!(stdout.contains("apply_gravity"));
    assert!(
        !stdout.contains("solve_pressure") && !stdout.contains("apply_viscosity"),
        "{stdout}"
    );
}

#[test]
fn dry_sand_pile_schedules_no_fluid_system() {
    let output = scour(&["check", repo_path("scenes/sand_pile.ron").to_str().unwrap()]);
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("\neffects: gravity, dem_contacts\n"),
        "{stdout}"
    );
    assert!(
        stdout.contains("step: step_sand") && stdout.contains("DEM: contact duration"),
        "{stdout}"
    );
    for fluid_system in [
        "predict_fluid",
        "apply_viscosity",
        "solve_pressure",
        "transfer_fluid_forces",
        "measure_probes",
    ] {
        assert!(
            !stdout.contains(fluid_system),
            "{fluid_system} scheduled for a dry scene:\n{stdout}"
        );
    }
}

#[test]
fn run_writes_metrics_and_summary() {
    let dir = scratch_dir("cli_run");
    let out = dir.join("out");
    let output = scour(&[
        "run",
        "--quiet",
        "--until",
        "0.01",
        "--out",
        out.to_str().unwrap(),
        repo_path("scenes/dam_break.ron").to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "time_s,step,dt_s,n_fluid,n_wall,n_dummy_wall,n_solid,kinetic_energy_j,potential_energy_j,max_speed_m_s,n_escaped_total,front_x_m,elastic_energy_j,max_wall_penetration_over_l0,min_pair_distance_over_l0"
    );
    assert_eq!(lines.count(), 3, "rows at 0, 0.005 and 0.01 s");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["steps"], 500);
    assert_eq!(summary["particles"]["fluid"], 800);
    assert!(summary["particle_steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(summary["diagnosis"].is_null());
}

#[test]
fn check_shows_the_redeposition_systems_and_parameters_only_when_listed() {
    let bed = repo_path("scenes/bed_still_water.ron");
    let without = scour(&["check", bed.to_str().unwrap()]);
    assert!(without.status.success(), "{}", stderr(&without));
    let stdout = String::from_utf8_lossy(&without.stdout);
    assert!(
        !stdout.contains("redeposit") && !stdout.contains("parameters of redeposition"),
        "{stdout}"
    );
    let dir = scratch_dir("cli_redeposition");
    let text = std::fs::read_to_string(&bed).unwrap().replacen(
        "\"recorder\",",
        "\"recorder\", \"redeposition\",",
        1,
    );
    let path = dir.join("with_redeposition.ron");
    std::fs::write(&path, text).unwrap();
    let with = scour(&["check", path.to_str().unwrap()]);
    assert!(with.status.success(), "{}", stderr(&with));
    let stdout = String::from_utf8_lossy(&with.stdout);
    for needle in [
        "parameters of redeposition: (rest_speed_m_s:0.02,dwell_time_s:0.05,min_bed_contacts:2,growth_time_s:0.05,max_fluid_compression:0.05,count_resting_grains:true)",
        "step: grow_redeposited_grains",
        "step: redeposit_grains",
        "observe (output times): measure_redeposition",
    ] {
        assert!(stdout.contains(needle), "`{needle}` missing: {stdout}");
    }
}

#[test]
fn profile_times_every_stage_and_changes_no_result() {
    let dir = scratch_dir("cli_profile");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "run",
            "--quiet",
            "--until",
            "0.02",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let scene = repo_path("scenes/dam_break.ron");
        args.push(scene.to_str().unwrap());
        let output = scour(&args);
        assert!(output.status.success(), "{}", stderr(&output));
        (out, stderr(&output))
    };
    let (plain, _) = run("plain", &[]);
    let (profiled, terminal) = run("profiled", &["--profile"]);
    assert!(terminal.contains("profile (wall time per stage):") && terminal.contains("Pressure"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(profiled.join("summary.json")).unwrap())
            .unwrap();
    let stages: Vec<&str> = summary["profile"]
        .as_array()
        .expect("a profile")
        .iter()
        .map(|s| s["stage"].as_str().unwrap())
        .collect();
    for stage in [
        "Gather",
        "ViscousForces",
        "Pressure",
        "Check",
        "Scatter",
        "Measure",
    ] {
        assert!(stages.contains(&stage), "{stage} missing from {stages:?}");
    }
    // Per system: each named system sits in its own stage, and the systems' times add
    // up to the stages' (the stamps split the same wall time).
    let systems = summary["system_profile"]
        .as_array()
        .expect("a system profile");
    let stage_of = |name: &str| {
        systems
            .iter()
            .find(|s| s["system"] == name)
            .unwrap_or_else(|| panic!("{name} missing from {systems:?}"))["stage"]
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(stage_of("gather_particles"), "Gather");
    assert_eq!(stage_of("apply_viscosity"), "ViscousForces");
    assert_eq!(stage_of("solve_pressure"), "Pressure");
    assert_eq!(stage_of("check_particle_placement"), "Check");
    assert_eq!(stage_of("scatter_particles"), "Scatter");
    assert_eq!(stage_of("measure_state"), "Measure");
    let seconds = |lines: &Vec<serde_json::Value>| -> f64 {
        lines.iter().map(|s| s["seconds"].as_f64().unwrap()).sum()
    };
    let (by_stage, by_system) = (
        seconds(summary["profile"].as_array().unwrap()),
        seconds(systems),
    );
    assert!(
        by_system <= by_stage && by_system > 0.9 * by_stage,
        "systems {by_system} s against stages {by_stage} s"
    );
    assert!(terminal.contains("profile (wall time per system):"));
    assert_eq!(summary["profiled_steps"], summary["steps"]);
    assert_eq!(
        std::fs::read(plain.join("metrics.csv")).unwrap(),
        std::fs::read(profiled.join("metrics.csv")).unwrap(),
        "profiling changed the results"
    );
    // A resumed run's profile covers the steps since the resume, not since the start.
    let (resumed, _) = run("resumed", &["--set", "output.checkpoint_interval_s=0.01"]);
    let summary_of = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
    };
    let steps_before = summary_of(&resumed)["steps"].as_u64().unwrap();
    let output = scour(&[
        "resume",
        "--quiet",
        "--profile",
        "--until",
        "0.03",
        resumed.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let after = summary_of(&resumed);
    let steps_after = after["steps"].as_u64().unwrap();
    assert!(steps_after > steps_before);
    assert_eq!(
        after["profiled_steps"].as_u64(),
        Some(steps_after - steps_before)
    );
}

/// A reader that closes the pipe before `scour check` writes (`scour check … | head`)
/// ends the output, not the program with a panic.
#[test]
fn check_into_a_closed_pipe_exits_cleanly() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_scour"))
        .args(["check", "scenes/weir_case2.ron"])
        .current_dir(repo_path(""))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let output = child.wait_with_output().unwrap();
    let message = stderr(&output);
    assert!(!message.contains("panicked"), "{message}");
    assert!(output.status.success(), "{message}");
}
