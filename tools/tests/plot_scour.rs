//! `plot_scour` draws the bed profiles and the scour size of a run directory as PNG
//! and SVG.

use std::process::Command;

#[test]
fn plot_scour_writes_png_and_svg_figures() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("plot_scour");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut profile = String::from("time_s,x_m,bed_y_m,initial_bed_y_m\n");
    let mut metrics = String::from("time_s,step,scour_depth_m,scour_length_m\n");
    for k in 0..5 {
        let t = k as f64 * 0.5;
        for b in 0..40 {
            let x = 0.13 + (b as f64 + 0.5) * 0.005;
            let hole = 0.004 * k as f64 * (-((x - 0.2) / 0.03).powi(2)).exp();
            profile.push_str(&format!("{t},{x},{},0\n", -hole));
        }
        metrics.push_str(&format!(
            "{t},{},{},{}\n",
            k * 10000,
            0.004 * k as f64,
            0.02 * k as f64
        ));
    }
    std::fs::write(dir.join("bed_profile.csv"), profile).unwrap();
    std::fs::write(dir.join("metrics.csv"), metrics).unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_plot_scour"))
        .arg(&dir)
        .args(["--times", "0,1,2"])
        .status()
        .unwrap();
    assert!(status.success());
    for name in ["bed_profile.png", "scour.png"] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name} is not a PNG");
    }
    for name in ["bed_profile.svg", "scour.svg"] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        assert!(
            text.contains("<svg") && text.contains("polyline"),
            "{name} is not a drawn SVG"
        );
    }
}

/// With `water_surface.csv` and the run's scene, the section figure draws the walls,
/// the bed and water at the experiment's times that the run reaches, and the
/// experiment's hole where it has one; a time after the run's end is named.
#[test]
fn plot_scour_draws_the_section_at_the_experiments_times() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("plot_section");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut profile = String::from("time_s,x_m,bed_y_m,initial_bed_y_m\n");
    let mut surface = String::from("time_s,x_m,water_y_m\n");
    let mut metrics = String::from("time_s,step,scour_depth_m,scour_length_m\n");
    for k in 0..=80 {
        let t = k as f64 * 0.05;
        for b in 0..158 {
            let x = 0.13 + (b as f64 + 0.5) * 0.005;
            profile.push_str(&format!("{t},{x},{},0\n", -0.01 * t / 4.0));
        }
        for b in 0..270 {
            let x = -0.11 + (b as f64 + 0.5) * 0.005;
            // A splash every third output, which the median leaves out.
            let y = if k % 3 == 0 { 0.1 } else { 0.01 };
            surface.push_str(&format!("{t},{x},{y}\n"));
        }
        metrics.push_str(&format!("{t},{},{},0.1\n", k * 1000, 0.01 * t / 4.0));
    }
    std::fs::write(dir.join("bed_profile.csv"), profile).unwrap();
    std::fs::write(dir.join("water_surface.csv"), surface).unwrap();
    std::fs::write(dir.join("metrics.csv"), metrics).unwrap();
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/weir_case2.ron");
    let output = Command::new(env!("CARGO_BIN_EXE_plot_scour"))
        .arg(&dir)
        .arg("--scene")
        .arg(&scene)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(
        stderr.contains("the experiment's 180 s is the simulation's 27.40 s, after the run's end"),
        "{stderr}"
    );
    let svg = std::fs::read_to_string(dir.join("section.svg")).unwrap();
    for text in [
        "weir, apron and floor",
        "bed, experiment 24 s (simulated 3.65 s)",
        "experiment 24 s: z_d 2.8 cm, L 16.0 cm (from the apron&apos;s end)",
    ] {
        assert!(svg.contains(text), "`{text}` missing from section.svg");
    }
    assert!(
        !svg.contains("3 min"),
        "a time after the run's end is drawn"
    );
    let png = std::fs::read(dir.join("section.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}
