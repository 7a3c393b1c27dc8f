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
