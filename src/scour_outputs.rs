//! Effect `scour_metrics`: the bed surface, the scour depth `z_d` and length `L` every
//! output interval (`scour_depth_m`, `scour_length_m` in metrics.csv), and the profile
//! itself in `DIR/bed_profile.csv` (`time_s, x_m, bed_y_m, initial_bed_y_m`). The
//! initial surface is the one of the first output, after any settling. The column
//! `apron_scour_depth_m` is the largest lowering within [`APRON_WINDOW_DIAMETERS`]
//! grain diameters downstream of the sand's upstream end, which is the apron's
//! downstream end below a weir: the depth at which the scour undermines the apron
//! (Yamamoto et al. 2018: groundsills fail from their downstream-end blocks).
//! `DIR/water_surface.csv` (`time_s, x_m, water_y_m`) gives the water surface at
//! the same times in bins of one spacing over the whole domain (a bin without
//! water has no row), for figures of the bed under the flow.

use std::fmt::Write;

use bevy_ecs::prelude::*;

use crate::metrics::Metrics;
use crate::outputs::TextOutputs;
use crate::plugin::{Plugin, SceneContext, SimulationBuilder};
use crate::run_info::OutputDirectory;
use crate::scene::vector;
use crate::schedule::Stage;
use scour_systems::clock::StepClock;

use scour_systems::geometry::bounding_box;
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::{Real, Vector};
use scour_systems::scour::{
    BedProfile, bed_surface, hole_flank_angles, lowering_between, scour_size, water_surface,
};

/// Width of the window at the apron's end for `apron_scour_depth_m`, in grain
/// diameters.
pub const APRON_WINDOW_DIAMETERS: Real = 10.0;

/// The bins of the bed and its initial and current surfaces.
#[derive(Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Scour {
    x_min: Real,
    bins: usize,
    bin_width: Real,
    floor: Real,
    diameter: Real,
    /// The surface at the first output.
    pub initial: Option<BedProfile>,
    /// The surface at the latest output.
    pub current: Option<BedProfile>,
}

/// Bins of the water surface: the domain's width in particle spacings.
#[derive(Resource, Clone, Copy, Debug)]
pub struct WaterSurfaceBins {
    x_min: Real,
    bin_width: Real,
    bins: usize,
}

/// `scour_metrics`: bed surface, scour depth and length, `bed_profile.csv`.
pub struct ScourMetricsEffect;

impl Plugin for ScourMetricsEffect {
    fn effect(&self) -> &'static str {
        "scour_metrics"
    }
    fn summary(&self) -> &'static str {
        "bed surface, scour depth and length (metrics) and bed_profile.csv"
    }
    fn check(&self, scene: &SceneContext) -> Result<(), String> {
        if scene.scene.sand_beds.is_empty() {
            return Err("effect `scour_metrics` needs a sand bed".into());
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let scene = builder.scene;
        let corners: Vec<Vector> = scene
            .sand_beds
            .iter()
            .flat_map(|b| b.polygon.iter().map(|&p| vector(p)))
            .collect();
        let (lo, hi) = bounding_box(&corners);
        let bin_width = scene.numerics.particle_spacing_m;
        builder.world.insert_resource(Scour {
            x_min: lo.x,
            bins: ((hi.x - lo.x) / bin_width).ceil() as usize,
            bin_width,
            floor: lo.y,
            diameter: scene
                .materials
                .sand
                .as_ref()
                .map_or(bin_width, |s| s.diameter_m),
            initial: None,
            current: None,
        });
        let (x_min, x_max) = (scene.domain.min_m.0, scene.domain.max_m.0);
        builder.world.insert_resource(WaterSurfaceBins {
            x_min,
            bin_width,
            bins: ((x_max - x_min) / bin_width).ceil() as usize,
        });
        builder
            .checkpoint::<Scour>()
            .add_metric("scour_depth_m")
            .add_metric("scour_length_m")
            .add_metric("apron_scour_depth_m")
            .add_metric("scour_upstream_flank_deg")
            .add_metric("scour_downstream_flank_deg");
        builder
            .add_systems(Stage::Measure, measure_scour)
            .add_systems(
                Stage::Record,
                (write_bed_profile, write_water_surface).chain(),
            );
    }
}

/// System: the bed surface and the size of the hole.
pub fn measure_scour(
    particles: Res<ParticleBuffers>,
    mut scour: ResMut<Scour>,
    mut metrics: ResMut<Metrics>,
) {
    let current = bed_surface(
        &particles,
        scour.diameter,
        scour.x_min,
        scour.bin_width,
        scour.bins,
        scour.floor,
    );
    let threshold = 0.5 * scour.diameter;
    let apron_window = (
        scour.x_min,
        scour.x_min + APRON_WINDOW_DIAMETERS * scour.diameter,
    );
    let initial = scour.initial.get_or_insert_with(|| current.clone());
    let (depth, length) = scour_size(initial, &current, threshold);
    metrics.set("scour_depth_m", depth);
    metrics.set("scour_length_m", length);
    metrics.set(
        "apron_scour_depth_m",
        lowering_between(initial, &current, apron_window.0, apron_window.1),
    );
    // NaN while a flank is too short to fit (no hole, or one a few bins deep).
    let (upstream, downstream) = hole_flank_angles(initial, &current, threshold);
    metrics.set("scour_upstream_flank_deg", upstream.unwrap_or(f64::NAN));
    metrics.set("scour_downstream_flank_deg", downstream.unwrap_or(f64::NAN));
    scour.current = Some(current);
}

/// System: appends the current profile to `DIR/bed_profile.csv`.
pub fn write_bed_profile(
    scour: Res<Scour>,
    directory: Option<Res<OutputDirectory>>,
    clock: Res<StepClock>,
    mut outputs: ResMut<TextOutputs>,
) {
    let Some(directory) = directory else { return };
    let (Some(initial), Some(current)) = (&scour.initial, &scour.current) else {
        return;
    };
    let mut rows = String::new();
    for ((x, y), y0) in current
        .centres()
        .zip(&current.surface)
        .zip(&initial.surface)
    {
        let _ = writeln!(rows, "{},{x},{y},{y0}", clock.time_s);
    }
    append_or_warn(
        &mut outputs,
        &directory.0,
        "bed_profile.csv",
        "time_s,x_m,bed_y_m,initial_bed_y_m",
        &rows,
    );
}

/// System: appends the water surface to `DIR/water_surface.csv`.
pub fn write_water_surface(
    particles: Res<ParticleBuffers>,
    bins: Res<WaterSurfaceBins>,
    directory: Option<Res<OutputDirectory>>,
    clock: Res<StepClock>,
    mut outputs: ResMut<TextOutputs>,
) {
    let Some(directory) = directory else { return };
    let surface = water_surface(
        &particles,
        bins.bin_width,
        bins.x_min,
        bins.bin_width,
        bins.bins,
    );
    let mut rows = String::new();
    for (k, y) in surface.iter().enumerate() {
        if let Some(y) = y {
            let x = bins.x_min + (k as Real + 0.5) * bins.bin_width;
            let _ = writeln!(rows, "{},{x},{y}", clock.time_s);
        }
    }
    append_or_warn(
        &mut outputs,
        &directory.0,
        "water_surface.csv",
        "time_s,x_m,water_y_m",
        &rows,
    );
}

/// Appends `rows` to an output file; a failed write is a warning, not the run's end
/// (the run's state and its other outputs are still good).
fn append_or_warn(
    outputs: &mut TextOutputs,
    directory: &std::path::Path,
    name: &str,
    header: &str,
    rows: &str,
) {
    if let Err(e) = outputs.append(directory, name, header, rows) {
        eprintln!("warning: {e:#}");
    }
}
