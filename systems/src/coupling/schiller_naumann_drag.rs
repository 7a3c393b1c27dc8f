//! Drag on a grain, eqs. 16–17:
//!
//! `F_D = ½ ρ_f A C_D |u_f − u_s| (u_f − u_s)`, `A = π d²/4`, with Schiller & Naumann
//! (1933): `C_D = 24/Re (1 + 0.15 Re^0.687)` for `Re ≤ 1000`, `0.44` above;
//! `Re = |u_f − u_s| d / ν`.

use crate::real::{Real, Vector};

/// Eq. 17: drag coefficient at particle Reynolds number `re` (> 0).
pub fn drag_coefficient(re: Real) -> Real {
    if re <= 1000.0 {
        24.0 / re * (1.0 + 0.15 * re.powf(0.687))
    } else {
        0.44
    }
}

/// Eq. 16: drag (N) for fluid density (kg/m³), projected area (m²), diameter (m),
/// kinematic viscosity (m²/s) and relative velocity `u_f − u_s` (m/s).
pub fn drag_force(
    fluid_density: Real,
    area: Real,
    diameter: Real,
    kinematic_viscosity: Real,
    relative: Vector,
) -> Vector {
    let speed = relative.length();
    if speed == 0.0 {
        return Vector::ZERO;
    }
    let re = speed * diameter / kinematic_viscosity;
    relative * (0.5 * fluid_density * area * drag_coefficient(re) * speed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drag_coefficient_matches_stokes_and_newton_limits() {
        // Stokes: C_D Re → 24 as Re → 0.
        assert!((drag_coefficient(1e-6) * 1e-6 - 24.0).abs() < 1e-3);
        assert_eq!(drag_coefficient(2000.0), 0.44);
        // At Re = 1000 the correlation gives 24/1000 (1 + 0.15 · 1000^0.687) ≈ 0.4237.
        assert!(
            (drag_coefficient(1000.0) - 0.024 * (1.0 + 0.15 * 1000f64.powf(0.687))).abs() < 1e-12
        );
    }

    #[test]
    fn drag_opposes_the_grain_relative_to_the_fluid() {
        let f = drag_force(1000.0, 1e-5, 0.005, 1e-6, Vector::new(0.0, 0.2));
        assert!(f.x == 0.0 && f.y > 0.0);
    }
}
