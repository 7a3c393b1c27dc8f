//! Linear spring–dashpot contact with a Coulomb slider, eqs. 13–15 of the paper
//! (Cundall & Strack 1979; constants after Hajivalie et al. 2012):
//!
//! - eq. 13, normal: `F_cn = k_n δ_n + η_n δ̇_n`, never attractive (clamped at 0);
//! - eq. 14, tangential: `F_cs = k_s δ_s + η_s δ̇_s`, capped at `μ |F_cn|` (slider);
//! - eq. 15: `δ_s = ∫_{t_c}^t δ̇_s dt`, integrated from the first contact and kept per
//!   contact pair until the pair separates, rotated into the current tangent plane
//!   each step. While the slider slips, `δ_s` is held at the slider's elastic limit
//!   `μ |F_cn| / k_s` (the spring of a slipping slider does not keep stretching).
//!
//! The constants come from the scene directly or from a nominal restitution
//! coefficient `e` (Hajivalie et al. 2012): `ζ = −ln e / √(π² + ln² e)`,
//! `η = 2 ζ √(m* k)` with the pair's effective mass `m*`, normal and tangential alike,
//! and `k_s = k_n / (2 (1 + ν))` with Poisson's ratio `ν`. That relation assumes a
//! force that may pull; since eq. 13 may not, the contact ends where the spring–dashpot
//! force first reaches zero, before the overlap does, and rebounds faster than `e`:
//! [`no_pull_restitution`] is the closed-form value that the model actually gives
//! (0.25 for a nominal 0.1, 0.52 for 0.5, 0.90 for 0.9).

use crate::real::{Real, Vector};

/// Spring and dashpot constants of one kind of contact.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactConstants {
    /// Normal stiffness `k_n` (N/m).
    pub normal_stiffness: Real,
    /// Tangential stiffness `k_s` (N/m).
    pub tangential_stiffness: Real,
    /// Normal damping `η_n` (N·s/m).
    pub normal_damping: Real,
    /// Tangential damping `η_s` (N·s/m).
    pub tangential_damping: Real,
    /// Coulomb friction coefficient `μ`.
    pub friction: Real,
}

/// Phase angle `ω_d t_f` at which the force of a no-pull spring–dashpot contact first
/// returns to zero, for damping ratio `ζ < 1`: `tan(ω_d t) = −2ζ√(1−ζ²)/(1−2ζ²)`.
pub fn force_zero_phase(zeta: Real) -> Real {
    let root = (1.0 - zeta * zeta).sqrt();
    std::f64::consts::PI - (2.0 * zeta * root).atan2(1.0 - 2.0 * zeta * zeta)
}

/// Restitution coefficient of the no-pull contact (the force clamped at zero), closed
/// form of the damped oscillator `m x'' + η x' + k x = 0` up to the instant its force
/// `k x + η x'` first reaches zero: `e = −x'(t_f)/x'(0)`.
pub fn no_pull_restitution(zeta: Real) -> Real {
    let root = (1.0 - zeta * zeta).sqrt();
    let phase = force_zero_phase(zeta);
    // x'(t)/v0 = e^{−ζ ω0 t} (cos ω_d t − ζ/√(1−ζ²) sin ω_d t), with ζ ω0 t = ζ φ / √(1−ζ²).
    -(-zeta * phase / root).exp() * (phase.cos() - zeta / root * phase.sin())
}

/// Textbook restitution `exp(−ζπ/√(1−ζ²))`, valid only if the force may pull.
pub fn textbook_restitution(zeta: Real) -> Real {
    (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp()
}

/// Damping ratio `ζ = −ln e / √(π² + ln² e)` of a nominal restitution coefficient.
pub fn damping_ratio(restitution: Real) -> Real {
    assert!(
        restitution > 0.0 && restitution <= 1.0,
        "restitution must lie in (0, 1]"
    );
    let log = restitution.ln();
    -log / (std::f64::consts::PI * std::f64::consts::PI + log * log).sqrt()
}

/// Duration (s) of a no-pull contact, first touch to zero force, for effective mass
/// `m*` (kg), stiffness `k_n` (N/m) and damping ratio `ζ`.
pub fn contact_duration(effective_mass: Real, normal_stiffness: Real, zeta: Real) -> Real {
    let omega_d = (normal_stiffness / effective_mass).sqrt() * (1.0 - zeta * zeta).sqrt();
    force_zero_phase(zeta) / omega_d
}

/// Normal stiffness (N/m) whose no-pull contact lasts `duration` (s).
pub fn stiffness_for_duration(effective_mass: Real, duration: Real, zeta: Real) -> Real {
    let omega_d = force_zero_phase(zeta) / duration;
    effective_mass * omega_d * omega_d / (1.0 - zeta * zeta)
}

/// Constants of a contact of effective mass `m*` (kg) with damping ratio `ζ`, normal
/// stiffness `k_n` (N/m), Poisson's ratio `ν` and friction `μ`.
pub fn constants_from_damping_ratio(
    effective_mass: Real,
    normal_stiffness: Real,
    zeta: Real,
    poisson_ratio: Real,
    friction: Real,
) -> ContactConstants {
    let tangential_stiffness = normal_stiffness / (2.0 * (1.0 + poisson_ratio));
    ContactConstants {
        normal_stiffness,
        tangential_stiffness,
        normal_damping: 2.0 * zeta * (effective_mass * normal_stiffness).sqrt(),
        tangential_damping: 2.0 * zeta * (effective_mass * tangential_stiffness).sqrt(),
        friction,
    }
}

/// The force of one contact on particle `i`, and the new tangential displacement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForce {
    /// Force on `i` (N).
    pub force: Vector,
    /// Tangential force on `i` (N), for the torque.
    pub tangential: Vector,
    /// Normal force magnitude `|F_cn|` (N), ≥ 0.
    pub normal_magnitude: Real,
    /// Tangential displacement `δ_s` to keep for the next step (m).
    pub displacement: Vector,
}

/// Eqs. 13–15 for a contact of `i` with a partner along the unit `normal` (from `i`
/// towards the partner), with `overlap` δ_n > 0 (m), the partner's contact-point
/// velocity relative to `i`'s contact point `relative_velocity` (m/s), the previous
/// tangential displacement (m) and the step `dt` (s).
#[inline]
pub fn contact_force(
    constants: &ContactConstants,
    normal: Vector,
    overlap: Real,
    relative_velocity: Vector,
    previous_displacement: Vector,
    dt: Real,
) -> ContactForce {
    let normal_speed = relative_velocity.dot(normal); // > 0: separating
    // Eq. 13 with δ̇_n = −normal_speed; no attraction.
    let normal_magnitude =
        (constants.normal_stiffness * overlap - constants.normal_damping * normal_speed).max(0.0);
    let tangential_velocity = relative_velocity - normal * normal_speed;
    // Eq. 15: rotate the stored displacement into the current tangent plane (keeping
    // its length), then integrate.
    let in_plane = previous_displacement - normal * previous_displacement.dot(normal);
    let previous_length = previous_displacement.length();
    let rotated = match in_plane.try_normalize() {
        Some(direction) => direction * previous_length,
        None => Vector::ZERO,
    };
    let mut displacement = rotated + tangential_velocity * dt;
    // Eq. 14: spring + dashpot, capped by the slider.
    let mut tangential = displacement * constants.tangential_stiffness
        + tangential_velocity * constants.tangential_damping;
    let limit = constants.friction * normal_magnitude;
    let magnitude = tangential.length();
    if magnitude > limit {
        tangential = if magnitude > 0.0 {
            tangential * (limit / magnitude)
        } else {
            Vector::ZERO
        };
        displacement = if constants.tangential_stiffness > 0.0 && magnitude > 0.0 {
            tangential / constants.tangential_stiffness
        } else {
            Vector::ZERO
        };
    }
    ContactForce {
        force: -normal * normal_magnitude + tangential,
        tangential,
        normal_magnitude,
        displacement,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_pull_restitution_exceeds_the_nominal_one() {
        assert!((no_pull_restitution(1e-9) - 1.0).abs() < 1e-6);
        for e in [0.1, 0.5, 0.9] {
            let zeta = damping_ratio(e);
            assert!((textbook_restitution(zeta) - e).abs() < 1e-12);
            // The no-pull contact ends earlier and rebounds faster than the textbook one.
            assert!(no_pull_restitution(zeta) > e);
        }
        // Undamped: the force returns to zero after half a period, at full speed.
        assert!((force_zero_phase(0.0) - std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn undamped_contact_lasts_half_a_period() {
        let t = contact_duration(2.0, 800.0, 0.0);
        assert!((t - std::f64::consts::PI / 20.0).abs() < 1e-12);
        let k = stiffness_for_duration(2.0, t, 0.0);
        assert!((k - 800.0).abs() < 1e-9);
    }

    #[test]
    fn slider_caps_the_tangential_force() {
        let c = ContactConstants {
            normal_stiffness: 1e4,
            tangential_stiffness: 4e3,
            normal_damping: 0.0,
            tangential_damping: 0.0,
            friction: 0.5,
        };
        // 1 mm overlap: |F_n| = 10 N; a large tangential displacement slips at 5 N.
        let f = contact_force(
            &c,
            Vector::Y,
            1e-3,
            Vector::ZERO,
            Vector::new(0.01, 0.0),
            1e-5,
        );
        assert!((f.normal_magnitude - 10.0).abs() < 1e-9);
        assert!((f.tangential.length() - 5.0).abs() < 1e-9);
        assert!((f.displacement.length() - 5.0 / 4e3).abs() < 1e-12);
        // Separating fast: the dashpot would pull, the force is clamped at zero.
        let c = ContactConstants {
            normal_damping: 100.0,
            ..c
        };
        let f = contact_force(
            &c,
            Vector::Y,
            1e-4,
            Vector::new(0.0, 1.0),
            Vector::ZERO,
            1e-5,
        );
        assert_eq!(f.normal_magnitude, 0.0);
    }
}
