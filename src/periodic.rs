//! A domain periodic along x (effect `periodic_x`): what a scene must satisfy for its
//! two ends to join, and how its particles are laid so that they do.
//!
//! The period is the domain's x range, `[min_m.x, max_m.x)`, of length `L`. The
//! particles are laid on the lattice and in the packing of one period only, so the
//! seam must fall between lattice columns and between grain columns: `L` is a whole
//! number of particle spacings and, with sand beds, of grain diameters. A wall that
//! crosses a seam must cross the other at the same heights (a floor at the same
//! level), and reach past both by the depth of its wall and dummy layers: the lattice
//! points behind it, and the grain contacts with it, are then those of an endless
//! wall. A periodic domain has no ends through which water enters or leaves: no
//! `inflow`, no `outflow`. A random packing is placed in one period with its overlaps
//! tested at the nearest image, so that it too joins at the seam.

use scour_systems::geometry::crossings;
use scour_systems::real::{Real, Vector};

use crate::error::SceneError;
use crate::scene::{SceneSource, vector};

/// The name of the effect.
pub const EFFECT: &str = "periodic_x";

/// Relative tolerance of "a whole number of spacings" and "the same height".
const TOLERANCE: Real = 1e-9;

/// The scene's period `(min, length)` (m), if it lists `periodic_x`.
pub fn period_of(scene: &crate::scene::Scene) -> Option<(Real, Real)> {
    scene.effects.iter().any(|e| e == EFFECT).then(|| {
        let (lo, hi) = (scene.domain.min_m.0, scene.domain.max_m.0);
        (lo, hi - lo)
    })
}

/// Whether `x` (m) lies in the period `[min, min + length)`.
pub fn in_period((min, length): (Real, Real), x: Real) -> bool {
    x >= min && x < min + length
}

/// Refuses a periodic scene whose ends do not join, naming the field.
pub fn validate(source: &SceneSource) -> Result<(), SceneError> {
    let scene = &source.scene;
    let Some((x0, length)) = period_of(scene) else {
        return Ok(());
    };
    let bad = |field: &str, message: String| Err(source.invalid(field, message));
    if scene.inflow.is_some() {
        return bad(
            "inflow",
            "a periodic domain (periodic_x) has no upstream end: remove the inflow".into(),
        );
    }
    if scene.outflow.is_some() {
        return bad(
            "outflow",
            "a periodic domain (periodic_x) has no downstream end: remove the outflow".into(),
        );
    }
    let n = &scene.numerics;
    let l0 = n.particle_spacing_m;
    let whole = |length: Real, unit: Real| {
        let count = length / unit;
        count.round() >= 1.0 && (count - count.round()).abs() < TOLERANCE * count.max(1.0)
    };
    if !whole(length, l0) {
        return bad(
            "domain.max_m",
            format!(
                "the period (the domain's length, {length} m) must be a whole number of particle spacings ({l0} m): {:.6} spacings",
                length / l0
            ),
        );
    }
    // The grid takes three query reaches at least (a disc must not meet its image).
    let reach = n
        .laplacian_radius_factor
        .max(n.number_density_radius_factor)
        .max(n.gradient_radius_factor)
        + n.neighbor_skin_factor;
    let shortest = 3.0 * reach * l0;
    if length < shortest {
        return bad(
            "domain.max_m",
            format!(
                "the period ({length} m) must be at least three neighbour reaches, {shortest} m"
            ),
        );
    }
    if let Some(sand) = &scene.materials.sand
        && scene
            .sand_beds
            .iter()
            .any(|b| b.packing == crate::scene::Packing::Hexagonal)
        && !whole(length, sand.diameter_m)
    {
        return bad(
            "domain.max_m",
            format!(
                "the period ({length} m) must be a whole number of grain diameters ({} m) for the bed's packing to join at the seam: {:.6} diameters",
                sand.diameter_m,
                length / sand.diameter_m
            ),
        );
    }
    let margin = n.wall_band_m();
    for (k, wall) in scene.walls.iter().enumerate() {
        let field = format!("walls.{k}.points");
        let line: Vec<Vector> = wall.points.iter().map(|&p| vector(p)).collect();
        let (at_start, at_end) = (crossings(&line, x0), crossings(&line, x0 + length));
        let joins = at_start.len() == at_end.len()
            && at_start
                .iter()
                .zip(&at_end)
                .all(|(a, b)| (a - b).abs() <= TOLERANCE * a.abs().max(b.abs()).max(1.0));
        if !joins {
            return bad(
                &field,
                format!(
                    "wall `{}` does not join across the periodic seam: it crosses x = {x0} at heights {at_start:?} and x = {} at {at_end:?}",
                    wall.name,
                    x0 + length
                ),
            );
        }
        let (lo, hi) = scour_systems::geometry::bounding_box(&line);
        if !at_start.is_empty() && (lo.x > x0 - margin || hi.x < x0 + length + margin) {
            return bad(
                &field,
                format!(
                    "wall `{}` crosses the periodic seam and must reach {margin} m (its wall and dummy layers) past both ends, to x = {} and x = {}; it spans [{}, {}]",
                    wall.name,
                    x0 - margin,
                    x0 + length + margin,
                    lo.x,
                    hi.x
                ),
            );
        }
    }
    Ok(())
}

/// Centres of the hexagonal packing of grains of `diameter` (m) in `polygon` over one
/// period `(min, length)`: the columns of [`scour_systems::dem::hexagonal_packing`]
/// anchored at the period's start, every other row shifted by `d/2`, each kept where
/// its disc lies in the polygon (a bed that crosses the seam reaches a radius past
/// both ends). With `length` a whole number of diameters, the last grain of each row
/// touches the first one's image across the seam.
pub fn hexagonal_packing(
    polygon: &[Vector],
    diameter: Real,
    (min, length): (Real, Real),
) -> Vec<Vector> {
    let columns = (length / diameter).round() as usize;
    let (lo, hi) = scour_systems::geometry::bounding_box(polygon);
    let row_height = diameter * 3f64.sqrt() / 2.0;
    let mut centres = Vec::new();
    for row in 0.. {
        let y = lo.y + 0.5 * diameter + row as Real * row_height;
        if y > hi.y {
            break;
        }
        let shift = if row % 2 == 1 { 0.5 * diameter } else { 0.0 };
        for column in 0..columns {
            let x = min + (column as Real + 0.5) * diameter + shift;
            // The shifted row's last grain sits on the seam: its image at the start.
            let p = Vector::new(if x >= min + length { x - length } else { x }, y);
            if scour_systems::dem::disc_inside(polygon, p, diameter) {
                centres.push(p);
            }
        }
    }
    centres
}

/// Centres of a random sequential addition of grains of `diameter` (m) in `polygon`
/// over one period `(min, length)`: as [`scour_systems::dem::random_packing`], with
/// candidates drawn in the period and overlaps tested at the nearest image, so that
/// no grain overlaps another across the seam. The same `seed` gives the same grains.
pub fn random_packing(
    polygon: &[Vector],
    diameter: Real,
    seed: u64,
    attempts_per_grain: u32,
    (min, length): (Real, Real),
) -> Vec<Vector> {
    let (lo, hi) = scour_systems::geometry::bounding_box(polygon);
    let image = scour_systems::neighbors::PeriodicX { min, length };
    let lattice = hexagonal_packing(polygon, diameter, (min, length)).len();
    let attempts = lattice.saturating_mul(attempts_per_grain as usize);
    let mut uniform = scour_systems::dem::uniform_sequence(seed);
    let mut centres: Vec<Vector> = Vec::new();
    for _ in 0..attempts {
        let p = Vector::new(min + uniform() * length, lo.y + uniform() * (hi.y - lo.y));
        let overlaps = centres
            .iter()
            .any(|q| image.nearest_image(*q - p).length_squared() < diameter * diameter);
        if !overlaps && scour_systems::dem::disc_inside(polygon, p, diameter) {
            centres.push(p);
        }
    }
    centres
}
