//! The tailwater depth: how deep the water stands downstream of the hole, the level
//! that a tail gate sets.
//!
//! A particle of the 2D E-MPS water stands for the area `l0²` of the initial lattice,
//! so the water in a vertical strip of width `w` is `h = N l0² / w` deep, `N` the
//! water particles whose centre lies in the strip. The count integrates the column:
//! a splash above the surface or a void below it moves it by a particle's area, not
//! by its height, as a highest-particle surface would.

use crate::components::Phase;
use crate::real::{Real, Vector};

/// Depth (m) of the water in the strip `|x − x_probe| < half_width` (m): the water
/// particles there times `particle_area` (m², `l0²`), over the strip's width.
pub fn water_depth_in_strip(
    position: &[Vector],
    phase: &[Phase],
    x_probe: Real,
    half_width: Real,
    particle_area: Real,
) -> Real {
    let count = position
        .iter()
        .zip(phase)
        .filter(|&(p, &phase)| phase == Phase::Fluid && (p.x - x_probe).abs() < half_width)
        .count();
    count as Real * particle_area / (2.0 * half_width)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lattice_column_is_as_deep_as_its_rows() {
        // Six rows of water on a lattice of 5 mm over a floor at y = 0, and grains and
        // walls in the strip that do not count.
        let l0 = 0.005;
        let mut position = Vec::new();
        let mut phase = Vec::new();
        for column in 0..40 {
            for row in 0..6 {
                position.push(Vector::new(
                    (column as Real + 0.5) * l0,
                    (row as Real + 0.5) * l0,
                ));
                phase.push(Phase::Fluid);
            }
            position.push(Vector::new((column as Real + 0.5) * l0, -0.5 * l0));
            phase.push(Phase::Wall);
            position.push(Vector::new((column as Real + 0.5) * l0, 7.0 * l0));
            phase.push(Phase::Solid);
        }
        let depth = water_depth_in_strip(&position, &phase, 0.1, 2.0 * l0, l0 * l0);
        assert!((depth - 6.0 * l0).abs() < 1e-12, "{depth}");
        // Outside the water: nothing.
        assert_eq!(
            water_depth_in_strip(&position, &phase, 1.0, 2.0 * l0, l0 * l0),
            0.0
        );
    }
}
