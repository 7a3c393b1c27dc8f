//! The tail gate (effect `tailgate`, scenes/tailgate.ron) and the inlet at the critical
//! depth of its discharge.
//!
//! - three crests at the weir's q: the tailwater rises with the crest, stands at the
//!   crest plus the head of a sharp-crested weir (Rehbock's discharge coefficient,
//!   `Cd = 0.611 + 0.08 H/P`, within 15 % of the head), and the water balance stays
//!   exact at every output;
//! - an inlet given q alone runs at the critical depth rounded to rows, and emits
//!   exactly q;
//! - bad gates and discharges are refused with the file, line and field, before
//!   anything is written.

mod common;

use std::process::Command;

use common::{assert_water_balance, repo_path, scene, scratch_dir, simulate, with_threads};

/// The head `H` (m) over a sharp crest `P` (m) high that passes `q` (m²/s):
/// `q = (2/3) Cd √(2g) H^{3/2}` with Rehbock's `Cd = 0.611 + 0.08 H/P`.
fn rehbock_head(q: f64, crest: f64, g: f64) -> f64 {
    let mut head = 0.03;
    for _ in 0..100 {
        let cd = 0.611 + 0.08 * head / crest;
        head = (q / (2.0 / 3.0 * cd * (2.0 * g).sqrt())).powf(2.0 / 3.0);
    }
    head
}

#[test]
fn a_higher_crest_holds_a_deeper_tailwater_at_the_weir_head_and_the_water_balance_stays_exact() {
    let (q, g) = (0.012, 9.81);
    let mut depths = Vec::new();
    for crest in [0.02, 0.03, 0.04] {
        let mut source = scene("scenes/tailgate.ron");
        source
            .apply_overrides(&[format!("tailgate.crest_height_m={crest}")])
            .unwrap();
        let (_, series) = with_threads(2, || simulate(source, 4.0));
        assert_water_balance(&series, &format!("crest {crest} m"));
        let removed = series.column("n_outflow_total");
        assert!(
            *removed.last().unwrap() > 200.0,
            "crest {crest} m: the water passes the gate"
        );
        // The last second: the pool is full (the outfall passes nearly q).
        let depth = series
            .mean_between("tailwater_depth_m", 3.0, f64::INFINITY)
            .unwrap();
        let head = rehbock_head(q, crest, g);
        println!(
            "crest {crest} m: tailwater {depth:.4} m, head {:.4} m (Rehbock {head:.4} m, {:+.1} %)",
            depth - crest,
            ((depth - crest) / head - 1.0) * 100.0
        );
        assert!(
            ((depth - crest) / head - 1.0).abs() < 0.15,
            "crest {crest} m: head {:.4} m against Rehbock's {head:.4} m",
            depth - crest
        );
        depths.push(depth);
    }
    assert!(
        depths.windows(2).all(|w| w[1] > w[0] + 0.005),
        "the tailwater must rise with the crest: {depths:?}"
    );
}

#[test]
fn an_inlet_given_q_alone_runs_at_the_critical_depth_and_emits_exactly_q() {
    // q = 0.015 m²/s: h_c = 2.84 cm, six rows of 5 mm, 0.5 m/s.
    let output = Command::new(env!("CARGO_BIN_EXE_scour"))
        .arg("check")
        .arg(repo_path("scenes/tailgate.ron"))
        .args(["--set", "inflow.unit_discharge_m2_s=0.015"])
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&output.stdout);
    assert!(
        report.contains("inlet: q = 0.015 m^2/s in 6 rows (0.03 m deep, the critical depth of q, (q^2/g)^(1/3) = 0.02841 m) at 0.50000 m/s"),
        "{report}"
    );
    let mut source = scene("scenes/tailgate.ron");
    source
        .apply_overrides(&["inflow.unit_discharge_m2_s=0.015".into()])
        .unwrap();
    let (_, series) = with_threads(2, || simulate(source, 0.3));
    let (time, emitted) = (series.column("time_s"), series.column("n_inflow_total"));
    let area = 0.005 * 0.005;
    for (t, n) in time.iter().zip(&emitted) {
        // Whole columns of six: within one column of q t.
        let volume = n * area;
        assert!(
            (volume - 0.015 * t).abs() <= 6.0 * area + 1e-12,
            "t = {t}: {volume} m² emitted, q t = {}",
            0.015 * t
        );
    }
}

/// `scour check` and `scour run` refuse `scene` with `overrides`, exit status 2, every
/// needle in the message, and nothing written.
fn assert_refused(scene: &str, overrides: &[&str], needles: &[&str]) {
    let name: String = overrides
        .join("_")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    // A folder that a refused run would create: it must not exist afterwards.
    let out = scratch_dir(&format!("tailgate_refused_{name}"));
    std::fs::remove_dir_all(&out).unwrap();
    for command in ["check", "run"] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_scour"));
        cmd.arg(command).arg(repo_path(scene));
        if command == "run" {
            cmd.args(["--quiet", "--out"]).arg(&out);
        }
        for o in overrides {
            cmd.args(["--set", o]);
        }
        let output = cmd.output().unwrap();
        let message = String::from_utf8_lossy(&output.stderr);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{command} {overrides:?}: {message}"
        );
        for needle in needles {
            assert!(
                message.contains(needle),
                "{command} {overrides:?}: `{needle}` missing from: {message}"
            );
        }
    }
    assert!(
        !out.exists(),
        "{overrides:?}: a refused run wrote {}",
        out.display()
    );
}

#[test]
fn bad_gates_and_discharges_are_refused_with_file_line_and_field() {
    let weir = "scenes/weir_case2_tailgate.ron";
    assert_refused(
        weir,
        &["tailgate.crest_height_m=0.3"],
        &[
            "weir_case2_tailgate.ron:42: field `tailgate.crest_height_m`",
            "above the domain's top",
        ],
    );
    assert_refused(
        weir,
        &["tailgate.x_m=0.5"],
        &[
            "weir_case2_tailgate.ron:42: field `tailgate.x_m`",
            "downstream of the sand, which reaches x = 0.92 m",
        ],
    );
    assert_refused(
        weir,
        &["tailgate.x_m=1.21"],
        &[
            "field `tailgate.x_m`",
            "upstream of the outfall at x = 1.22 m",
        ],
    );
    assert_refused(
        weir,
        &["tailgate.crest_height_m=0"],
        &[
            "field `tailgate.crest_height_m`",
            "must be a positive number, got 0",
        ],
    );
    for q in ["0", "-0.01"] {
        assert_refused(
            weir,
            &[&format!("inflow.unit_discharge_m2_s={q}")],
            &[
                "weir_case2_tailgate.ron:41: field `inflow.unit_discharge_m2_s`",
                "must be a positive number",
            ],
        );
    }
    assert_refused(
        "scenes/tailgate.ron",
        &["tailgate.probe_x_m=0.6"],
        &["field `tailgate.probe_x_m`", "between the inlet"],
    );
}

#[test]
fn a_gate_section_and_its_effect_come_together() {
    let dir = scratch_dir("tailgate_effect");
    let text = std::fs::read_to_string(repo_path("scenes/tailgate.ron")).unwrap();
    let without_effect = text.replace("\"outflow\", \"tailgate\",", "\"outflow\",");
    let without_section = text.replace(
        "tailgate: Some(Tailgate(x_m: 0.50, crest_height_m: 0.035, probe_x_m: 0.30)),",
        "",
    );
    assert_ne!(without_effect, text);
    assert_ne!(without_section, text);
    for (name, body, needles) in [
        (
            "no_effect.ron",
            without_effect,
            [
                "no_effect.ron:19: field `tailgate`",
                "list the effect `tailgate`",
            ],
        ),
        (
            "no_section.ron",
            without_section,
            [
                "field `effects`",
                "effect `tailgate` needs a `tailgate: Some(Tailgate(",
            ],
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, body).unwrap();
        let output = Command::new(env!("CARGO_BIN_EXE_scour"))
            .arg("check")
            .arg(&path)
            .output()
            .unwrap();
        let message = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{name}: {message}");
        for needle in needles {
            assert!(
                message.contains(needle),
                "{name}: `{needle}` missing: {message}"
            );
        }
    }
}

#[test]
fn the_pool_fills_the_channel_behind_the_gate_to_its_crest() {
    use scour_systems::components::Phase;
    let with = scene("scenes/weir_case2_tailgate.ron");
    let mut without = with.clone();
    without
        .apply_overrides(&["tailgate.pool=false".into()])
        .unwrap();
    let pool = scour::setup::generate_particles(&with).unwrap();
    let dry = scour::setup::generate_particles(&without).unwrap();
    let added = pool.count(Phase::Fluid) - dry.count(Phase::Fluid);
    // The bed under the crest (y = −0.0107 m): the sand's 1/12.5 slope from x = 0.42 m
    // (y = 0) to 0.92 m (y = −0.04 m), then the fixed 1/350 floor to the gate at 1.15 m.
    let floor = |x: f64| -0.04 + (-0.04086 + 0.04) * (x - 0.92) / (1.22 - 0.92);
    let crest = floor(1.15) + 0.03;
    let bed = |x: f64| {
        if x < 0.92 {
            -0.04 * (x - 0.42) / 0.5
        } else {
            floor(x)
        }
    };
    let steps = 100_000;
    let dx = (1.15 - 0.42) / steps as f64;
    let area: f64 = (0..steps)
        .map(|k| (crest - bed(0.42 + (k as f64 + 0.5) * dx)).max(0.0) * dx)
        .sum();
    let l0 = 0.005;
    println!(
        "pool: {added} particles, {:.5} m² against {area:.5} m² under the crest",
        added as f64 * l0 * l0
    );
    assert!(
        (added as f64 * l0 * l0 / area - 1.0).abs() < 0.05,
        "{added} particles for {area} m²"
    );
    let top = pool
        .particles
        .iter()
        .filter(|p| p.phase == Phase::Fluid && p.position.x > 0.5)
        .map(|p| p.position.y)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        top < crest && top > crest - l0,
        "pool surface {top} at crest {crest}"
    );
}
