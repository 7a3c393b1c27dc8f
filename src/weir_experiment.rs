//! The paper's movable-bed experiment below the weir (section 2.2), and the time
//! scale on which a simulation of it is compared with it.
//!
//! The experiment: sand of `d_e` = 0.76 mm, submerged specific gravity `R_e` = 1.65,
//! q = 0.012 m²/s; the scour depth `z_d` and length `L` at 24 s, 25 s and 3 min.
//!
//! **The time scale.** The simulation keeps the experiment's flume and flow but not
//! its sand: 5 mm grains with `R_s = R_e d_e / d_s` (0.25 in the paper's scenes), so
//! that `R d`, and with it the Shields number `θ = τ_b / (ρ R g d)` of the same bed
//! shear, are the experiment's. At the same `θ` a transport law gives the same
//! dimensionless bedload `q* = q_s / √(R g d³)`, so the volumetric transport rate
//! `q_s` scales with `√(R g d³)`. By the Exner equation `(1 − p) ∂z/∂t = −∂q_s/∂x`,
//! a hole of the same size then forms in a time inversely proportional to `q_s`: the
//! simulation at time `t` stands for the experiment at `k t`, with
//!
//! `k = √(R_s d_s³) / √(R_e d_e³)`,
//!
//! 6.57 for the paper's grains: the experiment's 24 s, 25 s, 3 min and 10 min are
//! 3.65 s, 3.81 s, 27.4 s and 91.35 s of simulation. What this assumes: a transport
//! law of the form `q* = f(θ)` the same for both sands (the grain Reynolds numbers
//! `u* d/ν` differ, about 30 against 200 at u* = 4 cm/s, where the Shields curve is
//! nearly flat), the same bed porosity `p`, a flow that the bed's
//! evolution leaves quasi-steady (the jet changes over seconds, the hole over tens of
//! seconds), and suspension negligible beside bedload. The paper's comparison of its
//! 20 s with the 3-minute experiment agrees with the factor to first order.

use crate::scene::Scene;

/// Grain diameter of the experiment's sand (m).
pub const GRAIN_DIAMETER_M: f64 = 0.76e-3;

/// Submerged specific gravity of the experiment's sand, `ρ_s/ρ − 1`.
pub const RELATIVE_DENSITY: f64 = 1.65;

/// One measurement of the experiment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Time after the water was let in (s).
    pub time_s: f64,
    /// Maximum scour depth `z_d` (m).
    pub scour_depth_m: f64,
    /// Scour length `L` (m).
    pub scour_length_m: f64,
}

/// The experiment's scour at 24 s, 25 s and 3 min (paper, section 2.2, Fig. 2).
pub const OBSERVATIONS: [Observation; 3] = [
    Observation {
        time_s: 24.0,
        scour_depth_m: 0.028,
        scour_length_m: 0.160,
    },
    Observation {
        time_s: 25.0,
        scour_depth_m: 0.023,
        scour_length_m: 0.185,
    },
    Observation {
        time_s: 180.0,
        scour_depth_m: 0.085,
        scour_length_m: 0.540,
    },
];

/// `k = √(R_s d_s³ / (R_e d_e³))`: experiment time per simulated time for grains of
/// `diameter_m` and submerged specific gravity `relative_density` (module docs).
pub fn time_scale_factor(diameter_m: f64, relative_density: f64) -> f64 {
    (relative_density * diameter_m.powi(3) / (RELATIVE_DENSITY * GRAIN_DIAMETER_M.powi(3))).sqrt()
}

/// The factor of `scene`'s sand; `None` without sand or without its specific
/// gravity in water.
pub fn scene_time_scale_factor(scene: &Scene) -> Option<f64> {
    let sand = scene.materials.sand.as_ref()?;
    Some(time_scale_factor(
        sand.diameter_m,
        sand.specific_gravity_in_water?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's grains: 5 mm, R = 0.25, against the 0.76 mm sand with R = 1.65:
    /// k = √(0.25 · 5³ / (1.65 · 0.76³)) = 6.568, so that the experiment's 24 s,
    /// 25 s, 3 min and 10 min are 3.65, 3.81, 27.4 and 91.35 s simulated (#32 gives
    /// 3.6–3.8 s, about 27 s and about 91 s).
    #[test]
    fn the_papers_grains_run_six_and_a_half_times_faster() {
        let k = time_scale_factor(0.005, 0.25);
        assert!((k - 6.5684).abs() < 1e-4, "{k}");
        let simulated: Vec<f64> = [24.0, 25.0, 180.0, 600.0].iter().map(|t| t / k).collect();
        for (got, want) in simulated.iter().zip([3.654, 3.806, 27.40, 91.35]) {
            assert!((got - want).abs() < 5e-3, "{got} against {want}");
        }
        // The experiment's own sand runs on the experiment's clock.
        assert!((time_scale_factor(GRAIN_DIAMETER_M, RELATIVE_DENSITY) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_factor_is_read_from_the_weir_scenes() {
        for file in ["scenes/weir_case1.ron", "scenes/weir_case2.ron"] {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file);
            let source = crate::scene::SceneSource::load(&path).unwrap();
            let k = scene_time_scale_factor(&source.scene).expect("sand with R");
            assert!((k - time_scale_factor(0.005, 0.25)).abs() < 1e-12, "{file}");
        }
    }
}
