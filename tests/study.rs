//! `scour study`: a tiny study runs end to end (two coarse dam breaks against
//! Koshizuka & Oka), and a study with an unknown parameter path, an unknown reference
//! or a quantity the scene cannot measure is refused before anything runs.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{repo_path, scratch_dir};
use scour::study::{
    KARMAN, PointResult, cheapest_within, compare_with_finest, convergence_order,
    keulegan_velocity, profile_against_log_law, rough_wall_log_law, terminal_velocity,
};

fn study(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scour"))
        .arg("study")
        .args(args)
        .output()
        .expect("scour runs")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Runs the shipped study `file` with two jobs into a fresh directory `name`, which
/// must succeed: the directory and `study.csv`.
fn run_shipped_study(name: &str, file: &str) -> (std::path::PathBuf, String) {
    let out = scratch_dir(name);
    let output = study(&[
        repo_path(file).to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    (out, csv)
}

#[test]
fn a_tiny_study_runs_end_to_end() {
    let (out, csv) = run_shipped_study("study_tiny", "tools/studies/ci_tiny.ron");
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    for row in &rows[1..] {
        let error: f64 = row.split(',').nth(3).unwrap().parse().unwrap();
        // The coarse fronts run ahead of the data by some per cent, not by 50 %.
        assert!(error > 0.0 && error < 0.5, "{row}");
        assert!(row.ends_with(",completed"), "{row}");
    }
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("| L/10 |") && md.contains("| L/14 |"), "{md}");
    assert!(
        md.contains("Observed order of convergence against the reference: "),
        "{md}"
    );
    assert!(
        md.contains("against the finest point (self-convergence): –"),
        "{md}"
    );
    assert!(md.contains("Cheapest within 5 %"), "{md}");
    for figure in ["error_vs_wall_time.svg", "error_vs_spacing.svg"] {
        let svg = std::fs::read_to_string(out.join(figure)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("L/10"), "{figure}");
    }
    // The report alone, from the points' outputs: the same table.
    let again = study(&[
        repo_path("tools/studies/ci_tiny.ron").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--report-only",
    ]);
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(std::fs::read_to_string(out.join("study.csv")).unwrap(), csv);
    assert!(
        std::fs::read_to_string(out.join("error_vs_spacing.svg"))
            .unwrap()
            .contains("fit against the reference: order")
    );
}

/// Writes a study file of 0.26 s of the dam break and returns its path.
fn study_file(dir: &Path, name: &str, body: &str) -> String {
    study_file_of(dir, name, "scenes/dam_break.ron", 0.26, body)
}

/// Writes a study file of `until_s` of the shipped `scene` and returns its path.
fn study_file_of(dir: &Path, name: &str, scene: &str, until_s: f64, body: &str) -> String {
    let path = dir.join(format!("{name}.ron"));
    std::fs::write(
        &path,
        format!(
            "Study(\n    name: \"{name}\",\n    scene: \"{}\",\n    until_s: Some({until_s}),\n{body}\n)\n",
            repo_path(scene).display()
        ),
    )
    .unwrap();
    path.to_string_lossy().into_owned()
}

fn assert_refused_before_running(dir: &Path, path: &str, needles: &[&str]) {
    let out = dir.join("out");
    let output = study(&[path, "--out", out.to_str().unwrap()]);
    let message = stderr(&output);
    assert!(!output.status.success(), "accepted: {path}");
    for needle in needles {
        assert!(message.contains(needle), "`{needle}` not in: {message}");
    }
    assert!(!out.exists(), "something ran before the refusal");
}

#[test]
fn a_study_with_an_unknown_parameter_path_is_refused_before_anything_runs() {
    let dir = scratch_dir("study_unknown_path");
    let path = study_file(
        &dir,
        "unknown_path",
        r#"    points: [
        StudyPoint(label: "fine", set: ["numerics.particle_spacing_m=0.0073"]),
        StudyPoint(label: "typo", set: ["numerics.particle_spacng_m=0.0073"]),
    ],
    quantity: DamBreakFront(probe: "front_x_m", column_width_m: 0.146),"#,
    );
    assert_refused_before_running(&dir, &path, &["point `typo`", "particle_spacng_m"]);
}

#[test]
fn a_model_variant_with_a_bad_parameter_section_is_refused_before_anything_runs() {
    let dir = scratch_dir("study_bad_variant");
    let path = study_file(
        &dir,
        "bad_variant",
        r#"    points: [
        StudyPoint(label: "eq. 11"),
        StudyPoint(label: "corrected", effects: ["corrected_pressure_gradient"], parameters: {"corrected_pressure_gradient": (form: "matrix")}),
        StudyPoint(label: "cubic", effects: ["corrected_pressure_gradient"], parameters: {"corrected_pressure_gradient": (form: "cubic")}),
    ],
    quantity: DamBreakFront(probe: "front_x_m", column_width_m: 0.146),"#,
    );
    assert_refused_before_running(
        &dir,
        &path,
        &[
            "point `cubic`",
            "corrected_pressure_gradient",
            "form",
            "unknown form `cubic`",
        ],
    );
    // A section for an effect the point does not add is refused too.
    let path = study_file(
        &dir,
        "unlisted_variant",
        r#"    points: [
        StudyPoint(label: "forgot the effect", parameters: {"corrected_pressure_gradient": (form: "matrix")}),
    ],
    quantity: DamBreakFront(probe: "front_x_m", column_width_m: 0.146),"#,
    );
    assert_refused_before_running(
        &dir,
        &path,
        &["point `forgot the effect`", "corrected_pressure_gradient"],
    );
}

#[test]
fn a_study_with_an_unknown_reference_is_refused_with_its_line() {
    let dir = scratch_dir("study_unknown_reference");
    let path = study_file(
        &dir,
        "unknown_reference",
        r#"    points: [StudyPoint(label: "a")],
    quantity: PaperFigure7(curve: 1),"#,
    );
    assert_refused_before_running(&dir, &path, &["unknown_reference.ron:6:", "PaperFigure7"]);
}

#[test]
fn a_quantity_the_scene_cannot_measure_is_refused() {
    let dir = scratch_dir("study_unmeasurable");
    let path = study_file(
        &dir,
        "unmeasurable",
        r#"    points: [StudyPoint(label: "a")],
    quantity: StillTankPressure(probe: "bottom_pressure_pa", from_s: 0.1),"#,
    );
    assert_refused_before_running(
        &dir,
        &path,
        &["point `a`", "Pressure probe named `bottom_pressure_pa`"],
    );
}

#[test]
fn a_point_without_an_effect_runs_without_it() {
    let dir = scratch_dir("study_without_effects");
    let path = study_file(
        &dir,
        "ablation",
        r#"    points: [
        StudyPoint(label: "with", set: ["numerics.particle_spacing_m=0.0146", "numerics.time_step_s=7.78667e-05", "numerics.sound_speed_m_s=30"]),
        StudyPoint(label: "without", without_effects: ["viscosity"], set: ["numerics.particle_spacing_m=0.0146", "numerics.time_step_s=7.78667e-05", "numerics.sound_speed_m_s=30"]),
    ],
    quantity: DamBreakFront(probe: "front_x_m", column_width_m: 0.146),"#,
    );
    let out = dir.join("out");
    let output = study(&[&path, "--out", out.to_str().unwrap(), "--jobs", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let scene = |point: &str| std::fs::read_to_string(out.join(point).join("scene.ron")).unwrap();
    assert!(scene("point-00").contains("\"viscosity\""));
    assert!(
        !scene("point-01").contains("\"viscosity\""),
        "{}",
        scene("point-01")
    );
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("-viscosity"), "{md}");
    // The runs differ (the fronts' histories, the last column but one of study.csv).
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let values: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|row| row.rsplit(',').nth(1).unwrap())
        .collect();
    assert_eq!(values.len(), 2, "{csv}");
    assert_ne!(values[0], values[1], "{csv}");
}

#[test]
fn a_point_without_an_effect_the_scene_lacks_is_refused() {
    let dir = scratch_dir("study_without_unknown");
    let path = study_file(
        &dir,
        "without_unknown",
        r#"    points: [StudyPoint(label: "laminar", without_effects: ["turbulence"])],
    quantity: DamBreakFront(probe: "front_x_m", column_width_m: 0.146),"#,
    );
    assert_refused_before_running(
        &dir,
        &path,
        &["point `laminar`", "`turbulence`", "does not have"],
    );
}

/// `RoughWallLaws` end to end on 0.3 s of the fixed-bed channel (the profile averaged
/// from 0.1 s): six values, the velocity ratios positive (the water starts from rest,
/// so far below the laws) and the walls' force a number.
#[test]
fn a_rough_wall_laws_study_measures_the_channel_s_velocity_and_profile() {
    let dir = scratch_dir("study_rough_wall_laws");
    let path = study_file_of(
        &dir,
        "rough",
        "scenes/open_channel.ron",
        0.3,
        r#"    set: ["materials.sand.specific_gravity_in_water=1.65", "gravity_m_s2.0=0.3924", "gravity_m_s2.1=-9.802149"],
    points: [StudyPoint(label: "S = 0.04", parameters: {"uniform_flow_metrics": (averaging_from_s: 0.1)})],
    quantity: RoughWallLaws(from_s: 0.1),"#,
    );
    let out = dir.join("out");
    let output = study(&[&path, "--out", out.to_str().unwrap()]);
    assert!(output.status.success(), "{}", stderr(&output));
    let csv = std::fs::read_to_string(out.join("study.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    let values: Vec<f64> = row
        .rsplit(',')
        .nth(1)
        .unwrap()
        .split(';')
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(values.len(), 6, "{row}");
    // θ = S h / (R d) with h about 4.8 cm.
    assert!((values[0] - 0.23).abs() < 0.03, "{row}");
    for ratio in &values[1..4] {
        assert!(*ratio > 0.0 && *ratio < 1.0, "{row}");
    }
    assert!(values[4].is_finite() && values[5].is_finite(), "{row}");
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("against Keulegan's law"), "{md}");
}

#[test]
fn rough_wall_laws_refuse_a_scene_without_the_channel_metrics_and_a_zero_roughness() {
    let dir = scratch_dir("study_rough_wall_refused");
    let path = study_file(
        &dir,
        "no_metrics",
        r#"    points: [StudyPoint(label: "a")],
    quantity: RoughWallLaws(from_s: 0.1),"#,
    );
    assert_refused_before_running(&dir, &path, &["point `a`", "`uniform_flow_metrics`"]);
    let path = study_file_of(
        &dir,
        "zero",
        "scenes/open_channel.ron",
        0.1,
        r#"    points: [StudyPoint(label: "b")],
    quantity: RoughWallLaws(from_s: 0.1, roughness_diameters: 0.0),"#,
    );
    assert_refused_before_running(
        &dir,
        &path,
        &["point `b`", "roughness_diameters must be positive"],
    );
}

/// Keulegan's law is the log law averaged over the depth, to within the few per cent
/// by which Keulegan's fitted constants differ: with `y0 = k_s/30`, `∫ from y0 to h`
/// of `(u*/κ) ln(y/y0) dy / h = (u*/κ)(ln(h/y0) − 1 + y0/h)`,
/// against `u* (6.25 + 5.75 log10(h/k_s))`, within 5 % for `h/k_s` from 3 to 30.
#[test]
fn keulegan_s_law_is_the_depth_averaged_log_law() {
    let (u_star, k_s) = (0.05, 0.0125);
    assert!((keulegan_velocity(u_star, 10.0 * k_s, k_s) - 12.0 * u_star).abs() < 1e-12);
    assert!(rough_wall_log_law(u_star, k_s / 30.0, k_s).abs() < 1e-12);
    for ratio in [3.0, 5.0, 10.0, 30.0] {
        let h = ratio * k_s;
        let y0 = k_s / 30.0;
        let averaged = u_star / KARMAN * ((h / y0).ln() - 1.0 + y0 / h);
        let gap = averaged / keulegan_velocity(u_star, h, k_s) - 1.0;
        assert!(gap.abs() < 0.05, "h/k_s = {ratio}: {gap}");
    }
    // A profile on the law is at ratio 1; one 20 % slow at 0.8; the rows below
    // 0.2 h and above h are not compared.
    let h = 0.05;
    let profile: Vec<(f64, f64)> = (0..12)
        .map(|k| (0.0025 + 0.005 * k as f64, 0.0))
        .map(|(y, _)| (y, rough_wall_log_law(u_star, y, k_s)))
        .collect();
    let (lo, hi) = profile_against_log_law(&profile, u_star, h, k_s).unwrap();
    assert!((lo - 1.0).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12);
    let mut slow: Vec<(f64, f64)> = profile.iter().map(|&(y, u)| (y, 0.8 * u)).collect();
    slow[0].1 = 0.0;
    slow[11].1 = 9.0;
    let (lo, hi) = profile_against_log_law(&slow, u_star, h, k_s).unwrap();
    assert!(
        (lo - 0.8).abs() < 1e-12 && (hi - 0.8).abs() < 1e-12,
        "{lo} {hi}"
    );
    assert!(profile_against_log_law(&profile[..2], u_star, h, k_s).is_none());
}

fn point(spacing_m: f64, error: f64, wall_time_s: f64) -> PointResult {
    PointResult {
        parameter: None,
        label: format!("{spacing_m}"),
        settings: String::new(),
        spacing_m,
        error,
        values: vec![error],
        error_to_finest: f64::NAN,
        wall_time_s,
        particle_steps: 1.0,
        peak_memory_bytes: None,
        status: "completed".into(),
        coordinates: Vec::new(),
        directory: String::new(),
    }
}

#[test]
fn the_fitted_order_and_the_cheapest_point_are_those_of_the_data() {
    // error = 3 h² exactly: order 2, constant 3.
    let results: Vec<PointResult> = [0.04, 0.02, 0.01]
        .iter()
        .zip([1.0, 8.0, 64.0])
        .map(|(&h, cost)| point(h, 3.0 * h * h, cost))
        .collect();
    let (order, constant) = convergence_order(&results, |r| r.error).unwrap();
    assert!((order - 2.0).abs() < 1e-12, "{order}");
    assert!((constant - 3.0).abs() < 1e-9, "{constant}");
    // 3 h²: 4.8e-3, 1.2e-3, 3e-4; within 2e-3 the cheapest is h = 0.02.
    assert_eq!(cheapest_within(&results, 2e-3).unwrap().spacing_m, 0.02);
    assert!(cheapest_within(&results, 1e-4).is_none());
    assert!(convergence_order(&results[..1], |r| r.error).is_none());
}

#[test]
fn gaps_to_the_finest_point_measure_the_discretisation_alone() {
    // A quantity converging as q(h) = 1 + h: the gaps to h = 0.01 are h − 0.01 over
    // 1.01, whatever the reference says.
    let mut results: Vec<PointResult> = [0.04, 0.02, 0.01]
        .iter()
        .map(|&h| PointResult {
            values: vec![1.0 + h],
            ..point(h, 0.5, 1.0)
        })
        .collect();
    compare_with_finest(&mut results);
    for r in &results[..2] {
        let expected = (r.spacing_m - 0.01) / 1.01;
        assert!(
            (r.error_to_finest - expected).abs() < 1e-12,
            "{}",
            r.error_to_finest
        );
    }
    assert!(
        results[2].error_to_finest.is_nan(),
        "the finest has no gap to itself"
    );
}

#[test]
fn the_terminal_velocity_solves_the_schiller_naumann_balance() {
    let (d, r, nu, g) = (0.005, 0.25, 1e-6, 9.81);
    let v = terminal_velocity(d, r, nu, g);
    let re = v * d / nu;
    let cd = 24.0 / re * (1.0 + 0.15 * re.powf(0.687));
    assert!((4.0 / 3.0 * r * g * d - cd * v * v).abs() < 1e-9, "v = {v}");
    // Stokes' law holds for a very fine grain.
    let (d, v) = (1e-5, terminal_velocity(1e-5, r, nu, g));
    let stokes = r * g * d * d / (18.0 * nu);
    assert!((v / stokes - 1.0).abs() < 0.01, "{v} vs {stokes}");
}

#[test]
fn a_matrix_is_the_product_of_its_axes_the_last_fastest() {
    let dir = scratch_dir("study_matrix_points");
    let path = dir.join("matrix.ron");
    std::fs::write(
        &path,
        r#"Study(
    name: "m",
    scene: "../../scenes/weir_case2_tailgate.ron",
    points: [StudyPoint(label: "listed")],
    matrix: [
        Axis(path: "inflow.unit_discharge_m2_s", values: [0.01, 0.012], label: "q"),
        Axis(path: "tailgate.crest_height_m", values: [0.02, 0.03, 0.04]),
    ],
    quantity: WeirScour(depth_m: 0.085, undermining_depth_m: 0.03),
)"#,
    )
    .unwrap();
    let study = scour::study::load(&path).unwrap();
    let points = study.all_points();
    let labels: Vec<&str> = points.iter().map(|(p, _)| p.label.as_str()).collect();
    assert_eq!(
        labels,
        [
            "listed",
            "q=0.01 crest_height_m=0.02",
            "q=0.01 crest_height_m=0.03",
            "q=0.01 crest_height_m=0.04",
            "q=0.012 crest_height_m=0.02",
            "q=0.012 crest_height_m=0.03",
            "q=0.012 crest_height_m=0.04",
        ]
    );
    assert_eq!(
        points[5].0.set,
        [
            "inflow.unit_discharge_m2_s=0.012",
            "tailgate.crest_height_m=0.03"
        ]
    );
    assert_eq!(points[5].1, [0.012, 0.03]);
    assert!(points[0].1.is_empty());
}

#[test]
fn a_tiny_matrix_reports_the_weir_values_and_draws_the_destruction_limit_chart() {
    let (out, csv) = run_shipped_study("study_matrix_tiny", "tools/studies/weir_matrix_tiny.ron");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 4, "{csv}");
    for row in &rows {
        assert!(row.ends_with(",completed"), "{row}");
        // z_d, L, the tailwater and the apron-end scour: four numbers, the tailwater
        // about the crest (the pool starts at it).
        let measured: Vec<f64> = row
            .rsplit(',')
            .nth(1)
            .unwrap()
            .split(';')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(measured.len(), 4, "{row}");
        assert!(measured.iter().all(|v| v.is_finite() && *v >= 0.0), "{row}");
        let crest: f64 = if row.contains("crest_m=0.02") {
            0.02
        } else {
            0.04
        };
        assert!(
            (measured[2] - crest).abs() < 0.01,
            "tailwater {} at crest {crest}",
            measured[2]
        );
    }
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("#### Destruction-limit matrix"), "{md}");
    assert!(md.contains("| crest_m \\ q_m2_s | 0.01 | 0.014 |"), "{md}");
    assert!(
        md.contains("The apron's end is undermined (scour there ≥ 1.5 cm) at: "),
        "{md}"
    );
    let svg = std::fs::read_to_string(out.join("destruction_limit.svg")).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("scour depth z_d"),
        "svg"
    );
    let png = std::fs::read(out.join("destruction_limit.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "png");
}
