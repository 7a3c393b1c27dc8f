//! The tail gate's geometry: the wall block that the scene's walls gain
//! ([`super::Scene::all_walls`]). What a gate must satisfy, its probe and its pool
//! are in [`crate::channel_ends`].

use scour_systems::geometry::crossings;
use scour_systems::real::{Real, Vector};

use super::{Scene, Wall, vector};

/// The name of the gate's wall in messages and recordings.
pub const WALL_NAME: &str = "tailgate";

/// The floor at `x` (m): the highest crossing of the scene's own walls there.
pub fn floor_at(walls: &[Wall], x: Real) -> Option<Real> {
    walls
        .iter()
        .flat_map(|w| {
            let line: Vec<Vector> = w.points.iter().map(|&p| vector(p)).collect();
            crossings(&line, x)
        })
        .max_by(Real::total_cmp)
}

/// The gate as a wall polyline (solid on its right): up the upstream face, along the
/// crest, down the downstream face; as thick as the wall band
/// ([`super::Numerics::wall_band_m`]), so that no lattice point inside it lies deeper
/// than that behind a face. `None` without a gate, or without a floor under it
/// (which the scene's validation refuses).
pub fn gate_wall(scene: &Scene) -> Option<Wall> {
    let gate = scene.tailgate.as_ref()?;
    let floor = floor_at(&scene.walls, gate.x_m)?;
    let crest = floor + gate.crest_height_m;
    let back = gate.x_m + scene.numerics.wall_band_m();
    Some(Wall {
        name: WALL_NAME.into(),
        points: vec![
            (gate.x_m, floor),
            (gate.x_m, crest),
            (back, crest),
            (back, floor_at(&scene.walls, back).unwrap_or(floor)),
        ],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_floor_is_the_highest_wall_line_at_x() {
        let walls = vec![
            Wall {
                name: "floor".into(),
                points: vec![(0.0, 0.0), (1.0, -0.1)],
            },
            Wall {
                name: "ceiling".into(),
                points: vec![(1.0, 0.5), (0.0, 0.5)],
            },
        ];
        assert_eq!(floor_at(&walls[..1], 0.5), Some(-0.05));
        assert_eq!(floor_at(&walls, 0.5), Some(0.5));
        assert_eq!(floor_at(&walls, 1.5), None);
    }
}
