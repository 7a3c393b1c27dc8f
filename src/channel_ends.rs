//! The channel's ends: the inlet's depth and discharge, and the tail gate with its
//! tailwater probe (effect `tailgate`).
//!
//! A flume's tail gate sets the downstream water level: the water must rise above its
//! crest to leave, so a higher crest gives a deeper tailwater (Yamamoto et al. 2018
//! organise the destruction limit of a groundsill by discharge and that level). The
//! gate is laid as a wall block `(wall_layers + dummy_layers) l0` thick, from the
//! floor (the highest wall line at its upstream face) up to the crest, so that both
//! faces and the crest carry pressure like any wall; behind it the water falls to the
//! floor and leaves at the outfall.

use scour_systems::real::{Real, Vector};

use crate::error::SceneError;
use crate::scene::gate::floor_at;
use crate::scene::{Scene, SceneSource, Tailgate, vector};
use scour_systems::geometry::crossings;

/// The name of the effect.
pub const EFFECT: &str = "tailgate";

/// Half-width of the tailwater probe's strip, in particle spacings.
pub const PROBE_HALF_WIDTH: Real = 2.0;

/// The downstream end of the sand (m): the largest abscissa of a sand bed's polygon
/// or a grain's centre; `None` without sand.
pub fn sand_end_x(scene: &Scene) -> Option<Real> {
    scene
        .sand_beds
        .iter()
        .flat_map(|b| b.polygon.iter().map(|p| p.0))
        .chain(scene.grains.iter().map(|g| g.at.0))
        .max_by(Real::total_cmp)
}

/// Where `tailwater_depth_m` is measured (m): `probe_x_m`, or halfway between the
/// downstream end of the sand (else the inlet, else the domain's start) and the gate.
pub fn probe_x(scene: &Scene, gate: &Tailgate) -> Real {
    gate.probe_x_m.unwrap_or_else(|| {
        let from = sand_end_x(scene)
            .or(scene.inflow.as_ref().map(|i| i.x_m))
            .unwrap_or(scene.domain.min_m.0);
        0.5 * (from + gate.x_m)
    })
}

/// The still pool behind the gate (`Tailgate::pool`): `(x_from, x_to, surface)` (m),
/// from the first column upstream of the gate where the bed (the highest wall line or
/// sand surface) reaches the crest, to the gate, filled to the crest. `None` without a
/// gate, or without a pool.
pub fn pool_extent(scene: &Scene) -> Option<(Real, Real, Real)> {
    let gate = scene.tailgate.as_ref().filter(|g| g.pool)?;
    let crest = floor_at(&scene.walls, gate.x_m)? + gate.crest_height_m;
    let l0 = scene.numerics.particle_spacing_m;
    let beds: Vec<Vec<Vector>> = scene
        .sand_beds
        .iter()
        .map(|b| {
            let mut ring: Vec<Vector> = b.polygon.iter().map(|&p| vector(p)).collect();
            ring.extend(ring.first().copied());
            ring
        })
        .collect();
    let bed_at = |x: Real| {
        beds.iter()
            .flat_map(|ring| crossings(ring, x))
            .chain(floor_at(&scene.walls, x))
            .fold(Real::NEG_INFINITY, Real::max)
    };
    let mut from = gate.x_m;
    while from - l0 > scene.domain.min_m.0 && bed_at(from - 0.5 * l0) < crest {
        from -= l0;
    }
    Some((from, gate.x_m, crest))
}

/// Refuses an inlet or a tail gate that cannot be simulated, naming the field: a
/// discharge or depth that is not positive, an inlet outside the domain; a gate
/// without its effect or outfall (or the effect without a gate), a crest that is not
/// positive or reaches above the domain, a gate upstream of the sand or not clear of
/// the outfall, a probe outside the channel between them.
pub fn validate(source: &SceneSource) -> Result<(), SceneError> {
    let scene = &source.scene;
    let bad = |field: &str, message: String| Err(source.invalid(field, message));
    let (lo, hi) = (vector(scene.domain.min_m), vector(scene.domain.max_m));
    let l0 = scene.numerics.particle_spacing_m;
    let g = vector(scene.gravity_m_s2).length();
    if let Some(inflow) = &scene.inflow {
        for (field, x) in [
            ("unit_discharge_m2_s", Some(inflow.unit_discharge_m2_s)),
            ("depth_m", inflow.depth_m),
            ("buffer_length_factor", Some(inflow.buffer_length_factor)),
        ] {
            if let Some(x) = x
                && !(x.is_finite() && x > 0.0)
            {
                return bad(
                    &format!("inflow.{field}"),
                    format!("must be a positive number, got {x}"),
                );
            }
        }
        if inflow.depth_m.is_none() && (g.is_nan() || g <= 0.0) {
            return bad(
                "inflow.depth_m",
                "the critical depth needs gravity: give the depth".into(),
            );
        }
        let depth = inflow.depth(g);
        if !((lo.x..=hi.x).contains(&inflow.x_m)
            && inflow.bottom_m >= lo.y
            && inflow.bottom_m + depth <= hi.y)
        {
            return bad(
                "inflow.x_m",
                format!(
                    "the inlet (x = {} m, from y = {} m over {depth:.4} m) must lie inside the domain {lo:?} to {hi:?}",
                    inflow.x_m, inflow.bottom_m
                ),
            );
        }
    }
    let listed = scene.effects.iter().any(|e| e == EFFECT);
    let Some(gate) = &scene.tailgate else {
        if listed {
            return bad(
                "effects",
                "effect `tailgate` needs a `tailgate: Some(Tailgate(x_m: ..., crest_height_m: ...))` section".into(),
            );
        }
        return Ok(());
    };
    if !listed {
        return bad(
            "tailgate",
            "the scene has a tail gate: list the effect `tailgate` (which lays it and measures the tailwater)".into(),
        );
    }
    if !(gate.crest_height_m.is_finite() && gate.crest_height_m > 0.0) {
        return bad(
            "tailgate.crest_height_m",
            format!("must be a positive number, got {}", gate.crest_height_m),
        );
    }
    if !(gate.x_m.is_finite() && gate.x_m > lo.x && gate.x_m < hi.x) {
        return bad(
            "tailgate.x_m",
            format!(
                "must lie inside the domain, {} to {} m, got {}",
                lo.x, hi.x, gate.x_m
            ),
        );
    }
    let Some(floor) = floor_at(&scene.walls, gate.x_m) else {
        return bad(
            "tailgate.x_m",
            format!(
                "no wall line crosses x = {} m: the gate needs a floor to stand on",
                gate.x_m
            ),
        );
    };
    let crest = floor + gate.crest_height_m;
    if crest > hi.y - l0 {
        return bad(
            "tailgate.crest_height_m",
            format!(
                "the crest, {} m above the floor at y = {floor:.4} m, lies at y = {crest:.4} m, above the domain's top less a spacing ({:.4} m)",
                gate.crest_height_m,
                hi.y - l0
            ),
        );
    }
    if let Some(end) = sand_end_x(scene)
        && gate.x_m <= end
    {
        return bad(
            "tailgate.x_m",
            format!(
                "the gate (x = {} m) must stand downstream of the sand, which reaches x = {end} m",
                gate.x_m
            ),
        );
    }
    if let Some(inflow) = &scene.inflow
        && gate.x_m <= inflow.x_m
    {
        return bad(
            "tailgate.x_m",
            format!(
                "the gate (x = {} m) must stand downstream of the inlet (x = {} m)",
                gate.x_m, inflow.x_m
            ),
        );
    }
    let Some(outflow) = &scene.outflow else {
        return bad(
            "outflow",
            "a tail gate needs the free outfall behind it: add `outflow: Some(OutflowBoundary(x_m: ...))` and the effect `outflow`".into(),
        );
    };
    let back = gate.x_m + scene.numerics.wall_band_m();
    if back + l0 > outflow.x_m {
        return bad(
            "tailgate.x_m",
            format!(
                "the gate (x = {} to {back:.4} m, its wall and dummy layers thick) must end a spacing upstream of the outfall at x = {} m",
                gate.x_m, outflow.x_m
            ),
        );
    }
    let probe = probe_x(scene, gate);
    let reach = PROBE_HALF_WIDTH * l0;
    let upstream = scene.inflow.as_ref().map_or(lo.x, |i| i.x_m);
    if !(probe.is_finite() && probe - reach >= upstream && probe + reach <= gate.x_m) {
        return bad(
            "tailgate.probe_x_m",
            format!(
                "the tailwater probe (x = {probe} m, ±{reach} m) must lie between the inlet or the domain's start (x = {upstream} m) and the gate (x = {} m)",
                gate.x_m
            ),
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_critical_depth_has_a_froude_number_of_one() {
        let (q, g) = (0.012, 9.81);
        let h = crate::scene::critical_depth(q, g);
        // The weir's q: 2.45 cm, which rounds to the paper's five 5 mm rows.
        assert!((h - 0.024_49).abs() < 1e-5, "{h}");
        let froude = q / (g * h * h * h).sqrt();
        assert!((froude - 1.0).abs() < 1e-12, "{froude}");
    }
}
