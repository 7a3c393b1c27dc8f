//! The quantities of interest of a study and their references: what a point's run is
//! checked for before it runs, and what is measured from its outputs.

use anyhow::{Context, Result, bail};

use super::Quantity;
use crate::scene::{Probe, SceneSource};

/// The Koshizuka & Oka (1996) surge front, `(T, x/L)`, shipped with the project.
pub const KOSHIZUKA_OKA_1996: &str = include_str!("../../data/dam_break_koshizuka_oka_1996.csv");

pub(super) fn check_quantity(quantity: &Quantity, source: &SceneSource) -> Result<()> {
    let scene = &source.scene;
    let has_probe = |name: &str, kind: fn(&Probe) -> bool| {
        scene.probes.iter().any(|p| p.name() == name && kind(p))
    };
    match quantity {
        Quantity::DamBreakFront { probe, .. } => {
            if !has_probe(probe, |p| matches!(p, Probe::SurgeFront { .. })) {
                bail!("DamBreakFront needs a SurgeFront probe named `{probe}` in the scene");
            }
        }
        Quantity::StillTankPressure { probe, .. } => {
            if !has_probe(probe, |p| matches!(p, Probe::Pressure { .. })) {
                bail!("StillTankPressure needs a Pressure probe named `{probe}` in the scene");
            }
            if scene.fluids.is_empty() {
                bail!("StillTankPressure needs water in the scene");
            }
        }
        Quantity::SettlingVelocity { probe, .. } => {
            if !has_probe(probe, |p| matches!(p, Probe::GrainSlip { .. })) {
                bail!("SettlingVelocity needs a GrainSlip probe named `{probe}` in the scene");
            }
        }
        Quantity::Bedload { .. } => {
            if !scene.effects.iter().any(|e| e == "uniform_flow_metrics")
                || scene.materials.sand.is_none()
            {
                bail!("Bedload needs the effect `uniform_flow_metrics` and sand");
            }
        }
        Quantity::RoughWallLaws {
            roughness_diameters,
            ..
        } => {
            if !scene.effects.iter().any(|e| e == "uniform_flow_metrics")
                || scene.materials.sand.is_none()
            {
                bail!("RoughWallLaws needs the effect `uniform_flow_metrics` and sand");
            }
            // NaN is refused too.
            if roughness_diameters.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                bail!(
                    "RoughWallLaws: roughness_diameters must be positive, not {roughness_diameters}"
                );
            }
        }
        Quantity::WeirScour { .. } => {
            if !scene.effects.iter().any(|e| e == "scour_metrics") {
                bail!("WeirScour needs the effect `scour_metrics`");
            }
        }
    }
    Ok(())
}

/// The Koshizuka & Oka data, `(T, x/L)`, up to `T = 3`.
pub fn koshizuka_oka() -> Vec<(f64, f64)> {
    KOSHIZUKA_OKA_1996
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .filter_map(|l| l.split_once(','))
        .filter_map(|(t, z)| Some((t.trim().parse().ok()?, z.trim().parse().ok()?)))
        .filter(|&(t, _): &(f64, f64)| t <= 3.0)
        .collect()
}

/// Wong & Parker's (2006) bedload law, `q* = 3.97 (θ − 0.0495)^1.5` (zero below the
/// threshold).
pub fn wong_parker(theta: f64) -> f64 {
    3.97 * (theta - 0.0495).max(0.0).powf(1.5)
}

/// Von Kármán's constant of the rough-wall laws, the mixing length's.
pub use scour_systems::emps::eddy_viscosity::KARMAN;

/// Keulegan's (1938) resistance law of a rough bed: the depth-averaged velocity (m/s)
/// of a uniform flow of depth `h` (m) over roughness `k_s` (m) at shear velocity
/// `u_star` (m/s), `U = u* (6.25 + 5.75 log10(h/k_s))`.
pub fn keulegan_velocity(u_star: f64, h: f64, k_s: f64) -> f64 {
    u_star * (6.25 + 5.75 * (h / k_s).log10())
}

/// The rough-wall log law (m/s) at `y` (m) above the bed, `u = (u*/κ) ln(30 y/k_s)`.
pub fn rough_wall_log_law(u_star: f64, y: f64, k_s: f64) -> f64 {
    u_star / KARMAN * (30.0 * y / k_s).ln()
}

/// The least and the largest ratio of a velocity profile `(y, u)` (m, m/s) to the
/// rough-wall log law over the upper 80 % of the depth `h` (`0.2 h ≤ y ≤ h`); `None`
/// where the profile has no point there.
pub fn profile_against_log_law(
    profile: &[(f64, f64)],
    u_star: f64,
    h: f64,
    k_s: f64,
) -> Option<(f64, f64)> {
    profile
        .iter()
        .filter(|&&(y, _)| y >= 0.2 * h && y <= h)
        .map(|&(y, u)| u / rough_wall_log_law(u_star, y, k_s))
        .fold(None, |range, ratio| match range {
            None => Some((ratio, ratio)),
            Some((lo, hi)) => Some((lo.min(ratio), hi.max(ratio))),
        })
}

/// The sampled rows of a `velocity_profile.csv` (`y_above_bed_m, u_m_s, samples`),
/// as `(y, u)`.
fn read_velocity_profile(path: &std::path::Path) -> Result<Vec<(f64, f64)>> {
    let table = crate::series::TimeSeries::read_csv(path)?;
    for name in ["y_above_bed_m", "u_m_s", "samples"] {
        if !table.has_column(name) {
            bail!("{} has no column `{name}`", path.display());
        }
    }
    let rows = table
        .column("y_above_bed_m")
        .into_iter()
        .zip(table.column("u_m_s"));
    Ok(rows
        .zip(table.column("samples"))
        .filter(|&(_, samples)| samples > 0.0)
        .map(|(row, _)| row)
        .collect())
}

/// Schiller–Naumann terminal velocity (m/s) of a grain of diameter `d` (m) and
/// specific gravity in water `r`, in water of viscosity `nu` (m²/s), under `g`
/// (m/s²): `(4/3) R g d = C_D(Re) v²`, solved by bisection.
pub fn terminal_velocity(d: f64, r: f64, nu: f64, g: f64) -> f64 {
    let cd = |re: f64| scour_systems::coupling::schiller_naumann_drag::drag_coefficient(re);
    let excess = |v: f64| 4.0 / 3.0 * r * g * d - cd(v * d / nu) * v * v;
    let (mut lo, mut hi) = (1e-9, 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if excess(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The quantity of interest of a completed run, as the values that are compared
/// (the front `x/L` at each data time; a mean pressure or slip velocity; `z_d` and
/// `L`; ratios to the rough-wall laws), and the reference's values for them. `dir`
/// is the run's output directory.
pub fn measure(
    quantity: &Quantity,
    source: &SceneSource,
    metrics: &crate::series::TimeSeries,
    dir: &std::path::Path,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let scene = &source.scene;
    let g = scene.gravity_m_s2.1.abs();
    let mean_after = |probe: &str, from_s: f64| {
        metrics
            .mean_between(probe, from_s, f64::INFINITY)
            .with_context(|| format!("no rows after {from_s} s"))
    };
    let last = |name: &str| -> Result<f64> {
        if !metrics.has_column(name) {
            bail!("metrics.csv has no column `{name}`");
        }
        metrics
            .column(name)
            .last()
            .copied()
            .with_context(|| format!("no rows of `{name}`"))
    };
    Ok(match quantity {
        Quantity::DamBreakFront {
            probe,
            column_width_m,
        } => {
            let scale = (2.0 * g / column_width_m).sqrt();
            let mut measured = Vec::new();
            let mut data = Vec::new();
            for (t, z) in koshizuka_oka() {
                let front = metrics.at_time(probe, t / scale).with_context(|| {
                    format!("the run ends before T = {t} (t = {:.4} s)", t / scale)
                })?;
                measured.push(front / column_width_m);
                data.push(z);
            }
            (measured, data)
        }
        Quantity::StillTankPressure { probe, from_s } => {
            let at = scene
                .probes
                .iter()
                .find_map(|p| match p {
                    Probe::Pressure { name, at } if name == probe => Some(*at),
                    _ => None,
                })
                .context("checked")?;
            let surface = scene
                .fluids
                .iter()
                .flat_map(|f| f.polygon.iter().map(|p| p.1))
                .fold(f64::NEG_INFINITY, f64::max);
            let exact = scene.materials.water.density_kg_m3 * g * (surface - at.1);
            (vec![mean_after(probe, *from_s)?], vec![exact])
        }
        Quantity::SettlingVelocity { probe, from_s } => {
            let sand = scene.materials.sand.as_ref().context("no sand")?;
            let exact = terminal_velocity(
                sand.diameter_m,
                sand.specific_gravity_in_water.unwrap_or(1.65),
                scene.materials.water.kinematic_viscosity_m2_s,
                g,
            );
            (vec![mean_after(probe, *from_s)?], vec![exact])
        }
        Quantity::Bedload { from_s } => {
            let theta = mean_after("shields_number", *from_s)?;
            (
                vec![theta, mean_after("bedload_number", *from_s)?],
                vec![theta, wong_parker(theta)],
            )
        }
        Quantity::RoughWallLaws {
            from_s,
            roughness_diameters,
        } => {
            let sand = scene.materials.sand.as_ref().context("no sand")?;
            let k_s = roughness_diameters * sand.diameter_m;
            let theta = mean_after("shields_number", *from_s)?;
            let depth = mean_after("flow_depth_m", *from_s)?;
            let tau = mean_after("bed_shear_stress_pa", *from_s)?;
            let u_star = (tau / scene.materials.water.density_kg_m3).sqrt();
            let velocity = mean_after("depth_averaged_velocity_m_s", *from_s)?;
            let profile = read_velocity_profile(&dir.join("velocity_profile.csv"))?;
            let (low, high) = profile_against_log_law(&profile, u_star, depth, k_s).context(
                "velocity_profile.csv has no sampled row in the upper 80 % of the depth",
            )?;
            // Printed, not compared: whether the flow is steady (the walls' force on
            // the water against τ_b) and the coupling's force on the grains.
            let walls = mean_after("wall_shear_on_water_pa", *from_s)?;
            let grains = mean_after("bed_grain_shear_pa", *from_s)?
                + mean_after("released_grain_shear_pa", *from_s)?;
            (
                vec![
                    theta,
                    velocity / keulegan_velocity(u_star, depth, k_s),
                    low,
                    high,
                    walls / tau,
                    grains / tau,
                ],
                vec![theta, 1.0, 1.0, 1.0, f64::NAN, f64::NAN],
            )
        }
        Quantity::WeirScour {
            depth_m, length_m, ..
        } => {
            let end = metrics.column("time_s").last().copied().unwrap_or(0.0);
            // The tailwater over the last half second: it fluctuates by a particle's
            // area over the probe's strip.
            let tailwater = if metrics.has_column("tailwater_depth_m") {
                metrics
                    .mean_between("tailwater_depth_m", end - 0.5, f64::INFINITY)
                    .unwrap_or(f64::NAN)
            } else {
                f64::NAN
            };
            (
                vec![
                    last("scour_depth_m")?,
                    last("scour_length_m")?,
                    tailwater,
                    last("apron_scour_depth_m")?,
                ],
                vec![
                    depth_m.unwrap_or(f64::NAN),
                    length_m.unwrap_or(f64::NAN),
                    f64::NAN,
                    f64::NAN,
                ],
            )
        }
    })
}

/// The largest relative gap between `values` and `reference`, value by value, over
/// the values that have a reference (NaN where a compared value is NaN, or where
/// none has a reference).
pub fn relative_gap(values: &[f64], reference: &[f64]) -> f64 {
    values
        .iter()
        .zip(reference)
        .filter(|(_, r)| !r.is_nan())
        .map(|(v, r)| ((v - r) / r).abs())
        .fold(None, |worst: Option<f64>, gap| {
            Some(match worst {
                _ if gap.is_nan() => f64::NAN,
                Some(w) if w.is_nan() => w,
                Some(w) => w.max(gap),
                None => gap,
            })
        })
        .unwrap_or(f64::NAN)
}
