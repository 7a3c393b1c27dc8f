//! The Foxglove layout of a run, `DIR/foxglove_layout.json`, made from its scene.
//!
//! - The 3D panel's camera is the viewer's 2D (orthographic) camera looking down on
//!   the x–y plane, x right and y up (`thetaOffset` 0): it is placed above
//!   `targetOffset` and shows `distance × aspect` by `distance` (Foxglove's and its
//!   fork's `CameraStateSettings`: `left = −distance/2 · aspect`, `top =
//!   distance/2`). The target is the domain's centre, and the distance fits the
//!   domain's width and height in a 6:5 panel ([`ASPECT`]) with a margin of 5 %, so
//!   that any wider panel shows it too. `phi` is 1°,
//!   not 0: the 2D mode locks the orbit controls' polar angle at `phi`, and at 0
//!   the azimuth is undefined, so the first zoom turned the view by 180°.
//! - The frame's axes and label are hidden: at the domain's scale they covered the
//!   inlet and the weir.
//! - The particles are drawn `l0` wide at a typical panel width of
//!   [`PANEL_WIDTH_PX`] pixels, so that they touch.
//! - Plots: the scour depth and length each on its own axis (with `scour_metrics`),
//!   the energies, and the current bed profile (`/bed_profile`, x against the bed
//!   elevation, with the initial bed).
//!
//! `tools/foxglove_layout.json` is this layout for `scenes/weir_case1.ron`
//! (`tests/recording.rs` keeps the two equal).

use serde_json::{Value, json};

use crate::scene::Scene;

/// Coordinate frame of every recorded message, which the 3D panel follows.
pub const FRAME_ID: &str = "scour";

/// Width over height of the 3D panel the camera is fitted to: 6:5, a little narrower
/// than what the panel gets in a 1920 × 1080 window beside the plots (measured in
/// Lichtblick: about 1250 × 930 px replaying a file, 1250 × 1000 live, where no
/// playback bar sits below), and far narrower than the window's 16:9, to which the
/// first layout was fitted: in a real window that one cut off the inlet and the
/// outfall.
pub const ASPECT: f64 = 6.0 / 5.0;

/// Margin around the domain, as a factor of the distance.
pub const MARGIN: f64 = 1.05;

/// A typical width of the 3D panel (px), for the particles' size.
pub const PANEL_WIDTH_PX: f64 = 1200.0;

/// The camera's polar angle (degrees): not 0, where the orbit's azimuth is undefined.
pub const PHI_DEG: f64 = 1.0;

/// The camera that frames the box `min`–`max` (m): target and distance (m).
pub fn fit(min: (f64, f64), max: (f64, f64)) -> ((f64, f64), f64) {
    let (width, height) = (max.0 - min.0, max.1 - min.1);
    let centre = (0.5 * (min.0 + max.0), 0.5 * (min.1 + max.1));
    (centre, height.max(width / ASPECT) * MARGIN)
}

/// What the 2D camera of a layout's `cameraState` shows in a panel of `aspect`:
/// `(min, max)` (m).
pub fn visible_box(camera: &Value, aspect: f64) -> Option<((f64, f64), (f64, f64))> {
    let distance = camera["distance"].as_f64()?;
    let target = camera["targetOffset"].as_array()?;
    let (x, y) = (target.first()?.as_f64()?, target.get(1)?.as_f64()?);
    let (half_w, half_h) = (0.5 * distance * aspect, 0.5 * distance);
    Some(((x - half_w, y - half_h), (x + half_w, y + half_h)))
}

fn plot(title: &str, paths: &[(&str, &str)]) -> Value {
    json!({
        "foxglovePanelTitle": title,
        "paths": paths
            .iter()
            .map(|(value, label)| json!({
                "value": value,
                "label": label,
                "enabled": true,
                "timestampMethod": "receiveTime",
            }))
            .collect::<Vec<_>>(),
        "showXAxisLabels": true,
        "showYAxisLabels": true,
        "showLegend": true,
        // Floating, and without the values: a legend above the plot, or one with
        // the values, took half of a plot's height in the viewer.
        "legendDisplay": "floating",
        "showPlotValuesInLegend": false,
        "isSynced": true,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    })
}

/// The layout of a run of `scene`.
pub fn layout(scene: &Scene) -> Value {
    let min = scene.domain.min_m;
    let max = scene.domain.max_m;
    let ((cx, cy), distance) = fit(min, max);
    let scour = scene.effects.iter().any(|e| e == "scour_metrics");
    // Pixels per metre at the typical panel width, times the spacing.
    let point_size =
        (scene.numerics.particle_spacing_m * PANEL_WIDTH_PX / (distance * ASPECT)).max(1.0);
    let mut config = serde_json::Map::new();
    config.insert(
        "3D!scour".into(),
        json!({
            "cameraState": {
                "perspective": false,
                "distance": distance,
                "phi": PHI_DEG,
                "thetaOffset": 0,
                "targetOffset": [cx, cy, 0],
                "target": [0, 0, 0],
                "targetOrientation": [0, 0, 0, 1],
                "fovy": 45,
                "near": 0.01,
                "far": 100,
            },
            "followMode": "follow-none",
            "followTf": FRAME_ID,
            "scene": {
                "enableStats": false,
                "backgroundColor": "#15181c",
                "transforms": { "showLabel": false },
            },
            "transforms": { format!("frame:{}", FRAME_ID): { "visible": false } },
            "topics": {
                "/particles": {
                    "visible": true,
                    "pointSize": (point_size * 10.0).round() / 10.0,
                    "pointShape": "circle",
                    "colorMode": "colormap",
                    "colorField": "speed",
                    "colorMap": "turbo",
                    "explicitAlpha": 1,
                    "minValue": 0,
                    "maxValue": 1.5,
                },
                "/geometry": { "visible": true },
                "/bed": { "visible": true },
            },
            "layers": {},
            "publish": { "type": "point" },
            "imageMode": {},
        }),
    );
    let mut plots = Vec::new();
    if scour {
        plots.push((
            "Plot!scour_depth",
            plot(
                "scour depth z_d (m)",
                &[
                    ("/metrics.scour_depth_m", "z_d"),
                    ("/metrics.apron_scour_depth_m", "at the apron's end"),
                ],
            ),
        ));
        plots.push((
            "Plot!scour_length",
            plot("scour length L (m)", &[("/metrics.scour_length_m", "L")]),
        ));
    }
    plots.push((
        "Plot!energy",
        plot(
            "energy (J/m)",
            &[
                ("/metrics.kinetic_energy_j", "kinetic"),
                ("/metrics.potential_energy_j", "potential"),
                ("/metrics.elastic_energy_j", "elastic"),
            ],
        ),
    ));
    if scour {
        let mut bed = plot(
            "bed profile: elevation (m) against x (m)",
            &[
                ("/bed_profile.bed_y_m[:]", "bed"),
                ("/bed_profile.initial_bed_y_m[:]", "initial bed"),
            ],
        );
        bed["xAxisVal"] = json!("currentCustom");
        bed["xAxisPath"] = json!({ "value": "/bed_profile.x_m[:]", "enabled": true });
        plots.push(("Plot!bed_profile", bed));
    }
    // The plots in a column beside the 3D panel, of equal heights: the mosaic splits
    // each node between its first panel and the rest, so the node over `n` panels
    // gives the first 1/n (at 50 % throughout, the last two got an eighth each).
    let mut column: Option<Value> = None;
    for (below, (id, panel)) in plots.iter().rev().enumerate() {
        config.insert((*id).into(), panel.clone());
        column = Some(match column {
            None => json!(id),
            Some(rest) => json!({
                "first": id,
                "second": rest,
                "direction": "column",
                "splitPercentage": 100.0 / (below + 1) as f64,
            }),
        });
    }
    json!({
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1 },
        "layout": {
            "first": "3D!scour",
            "second": column.expect("the energies at least"),
            "direction": "row",
            "splitPercentage": 65,
        },
    })
}

/// [`layout`] as the text written to `foxglove_layout.json`.
pub fn layout_text(scene: &Scene) -> String {
    serde_json::to_string_pretty(&layout(scene)).expect("a layout serialises") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fitted_camera_shows_the_box_in_a_6_5_panel() {
        // A wide box (the weir's 1.36 × 0.27 m): the width decides.
        let ((cx, cy), d) = fit((-0.11, -0.12), (1.25, 0.15));
        assert!((cx - 0.57).abs() < 1e-12 && (cy - 0.015).abs() < 1e-12);
        assert!((d - 1.36 / ASPECT * MARGIN).abs() < 1e-12);
        // A tall one (a dam-break tank): the height does.
        let (_, d) = fit((0.0, 0.0), (0.5, 1.0));
        assert!((d - MARGIN).abs() < 1e-12);
    }

    /// The height of each plot: the product of the shares down the mosaic's tree.
    fn heights(node: &Value, share: f64, out: &mut Vec<(String, f64)>) {
        match node {
            Value::String(id) => out.push((id.clone(), share)),
            _ => {
                let first = node["splitPercentage"].as_f64().unwrap_or(50.0) / 100.0;
                heights(&node["first"], share * first, out);
                heights(&node["second"], share * (1.0 - first), out);
            }
        }
    }

    #[test]
    fn the_plots_share_the_column_equally() {
        let source = crate::scene::SceneSource::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/weir_case1.ron"),
        )
        .unwrap();
        let layout = layout(&source.scene);
        let mut plots = Vec::new();
        heights(&layout["layout"]["second"], 1.0, &mut plots);
        assert_eq!(plots.len(), 4, "{plots:?}");
        for (id, height) in &plots {
            assert!((height - 0.25).abs() < 1e-12, "{id}: {height}");
        }
    }
}
