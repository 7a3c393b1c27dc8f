//! Lift on a grain, eq. 18 with the direction that physics.md settles:
//!
//! `|F_L| = ½ ρ_f A C_L |u_f − u_s|²`, `C_L = 0.2`, perpendicular to the relative
//! velocity in the plane and pointing away from the bed (eq. 18 as printed repeats the
//! drag direction; a lift along the relative velocity would just be more drag). Where
//! no bed side is defined (a grain in suspension), there is no lift.

use crate::real::{Real, Vector};

/// Eq. 18: lift (N) for fluid density (kg/m³), projected area (m²), lift coefficient,
/// relative velocity `u_f − u_s` (m/s) and the unit direction away from the bed.
pub fn lift_force(
    fluid_density: Real,
    area: Real,
    lift_coefficient: Real,
    relative: Vector,
    away_from_bed: Option<Vector>,
) -> Vector {
    let (Some(away), Some(direction)) = (away_from_bed, relative.try_normalize()) else {
        return Vector::ZERO;
    };
    let mut perpendicular = direction.perp();
    if perpendicular.dot(away) < 0.0 {
        perpendicular = -perpendicular;
    }
    perpendicular * (0.5 * fluid_density * area * lift_coefficient * relative.length_squared())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lift_is_perpendicular_and_points_away_from_the_bed() {
        let f = lift_force(
            1000.0,
            2e-5,
            0.2,
            Vector::new(0.5, 0.0),
            Some(Vector::new(0.1, 1.0).normalize()),
        );
        assert!(f.x.abs() < 1e-15 && f.y > 0.0);
        assert!((f.y - 0.5 * 1000.0 * 2e-5 * 0.2 * 0.25).abs() < 1e-15);
        assert_eq!(
            lift_force(1000.0, 2e-5, 0.2, Vector::new(0.5, 0.0), None),
            Vector::ZERO
        );
    }
}
