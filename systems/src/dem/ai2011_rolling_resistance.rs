//! Rolling resistance: the elastic–plastic spring–dashpot model, "type C" of Ai, Chen,
//! Rotter & Ooi (2011), Powder Technology 206: 269–282, for discs in the vertical
//! plane.
//!
//! Spheres that roll freely do not hold a slope: with the paper's contact law alone a
//! pile spreads to a few degrees. Model C puts a rolling spring, a limit and a dashpot
//! at each contact:
//!
//! - relative rotation increment (Ai eq. 12, in 2D a scalar): `Δθ_r = (ω_i − ω_j) Δt`,
//!   with `ω_j = 0` for a wall;
//! - spring torque, incremental (Ai eq. 13): `M_k(t + Δt) = M_k(t) − k_r Δθ_r`, with
//!   the rolling stiffness (Ai eq. 15, after Iwashita & Oda) `k_r = 2.25 k_n μ_r² R*²`
//!   (N m/rad);
//! - limit (Ai eq. 14): `|M_k| ≤ M_m = μ_r R* |F_n|` (N m); the spring is held at the
//!   limit while it slips, as the tangential slider is;
//! - dashpot (Ai eqs. 16–19): `M_d = −C_r ω_r` while `|M_k| < M_m`, and none at the
//!   limit (Ai's `f = 0`), with `C_r = 2 η_r √(I_r k_r)` (N m s/rad), `η_r` the
//!   rolling damping ratio and `I_r = (1/(I_i + m_i r_i²) + 1/(I_j + m_j r_j²))⁻¹`
//!   the equivalent moment of inertia for the rolling mode (a wall has infinite
//!   inertia);
//! - the torque on grain `i` is `M_k + M_d`.
//!
//! `R*` is the effective rolling radius `r_i r_j / (r_i + r_j)`: `d/4` between two
//! equal grains, `d/2` against a wall. With `μ_r = 0` the stiffness, the limit and the
//! dashpot vanish and the contact rolls freely, as without the model.
//!
//! Closed forms the tests check: a sphere (`I = 0.4 m r²`) rolling on a floor under
//! the limit torque decelerates at `a = μ_r g R*/(1.4 r) = μ_r g / 1.4`; on an incline
//! it stays at rest while `tan θ ≤ μ_r R*/r = μ_r` and rolls down above it at
//! `g (sin θ − μ_r cos θ) / 1.4`.
//!
//! The grain keeps `M_k` of each contact in its contact history, keyed by the
//! partner's id like the tangential displacement; the partner's copy is the exact
//! negative (the arithmetic is antisymmetric in `i` and `j`).

use crate::real::Real;

/// Constants of the rolling resistance of one kind of contact.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RollingConstants {
    /// Rolling stiffness `k_r = 2.25 k_n μ_r² R*²` (N m/rad).
    pub stiffness: Real,
    /// Rolling damping `C_r = 2 η_r √(I_r k_r)` (N m s/rad).
    pub damping: Real,
    /// Lever of the limit torque `μ_r R*` (m): `M_m = μ_r R* |F_n|`.
    pub limit_arm: Real,
}

impl RollingConstants {
    /// The constants of a contact of normal stiffness `k_n` (N/m), effective rolling
    /// radius `R*` (m) and rolling inertia `I_r` (kg m²), for rolling coefficient
    /// `μ_r` and damping ratio `η_r`.
    pub fn new(
        normal_stiffness: Real,
        effective_radius: Real,
        rolling_inertia: Real,
        coefficient: Real,
        damping_ratio: Real,
    ) -> Self {
        let stiffness = 2.25 * normal_stiffness * (coefficient * effective_radius).powi(2);
        Self {
            stiffness,
            damping: 2.0 * damping_ratio * (rolling_inertia * stiffness).sqrt(),
            limit_arm: coefficient * effective_radius,
        }
    }
}

/// Rolling resistance of the grain–grain and grain–wall contacts of a sand.
#[derive(
    bevy_ecs::prelude::Resource,
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct RollingResistance {
    /// Between two grains: `R* = d/4`, `I_r = (I + m r²)/2`.
    pub grain: RollingConstants,
    /// Between a grain and a wall: `R* = d/2`, `I_r = I + m r²`.
    pub wall: RollingConstants,
}

impl RollingResistance {
    /// For equal spheres of diameter `d` (m), mass `m` (kg) and moment of inertia
    /// `I` (kg m²), with the normal stiffnesses (N/m) of their grain and wall contacts.
    pub fn for_equal_spheres(
        diameter: Real,
        mass: Real,
        inertia: Real,
        grain_normal_stiffness: Real,
        wall_normal_stiffness: Real,
        coefficient: Real,
        damping_ratio: Real,
    ) -> Self {
        let r = 0.5 * diameter;
        let own = inertia + mass * r * r;
        Self {
            grain: RollingConstants::new(
                grain_normal_stiffness,
                0.5 * r,
                0.5 * own,
                coefficient,
                damping_ratio,
            ),
            wall: RollingConstants::new(wall_normal_stiffness, r, own, coefficient, damping_ratio),
        }
    }
}

/// The rolling torque of one contact on grain `i`, and its spring torque to keep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RollingMoment {
    /// Torque on `i`, `M_k + M_d` (N m, counter-clockwise positive).
    pub torque: Real,
    /// Spring torque `M_k` to keep for the next step (N m).
    pub spring: Real,
}

/// Model C for one contact: `relative_spin = ω_i − ω_j` (rad/s), the contact's normal
/// force `|F_n|` (N), the spring torque kept from the last step (N m) and the step
/// `dt` (s).
#[inline]
pub fn rolling_moment(
    constants: &RollingConstants,
    normal_force: Real,
    relative_spin: Real,
    previous_spring: Real,
    dt: Real,
) -> RollingMoment {
    let limit = constants.limit_arm * normal_force;
    let trial = previous_spring - constants.stiffness * relative_spin * dt;
    if trial.abs() < limit {
        RollingMoment {
            torque: trial - constants.damping * relative_spin,
            spring: trial,
        }
    } else {
        // Fully mobilised: the spring slips at the limit, the dashpot is off.
        let spring = limit.copysign(trial);
        RollingMoment {
            torque: spring,
            spring,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constants() -> RollingConstants {
        RollingConstants::new(62.9, 1.25e-3, 1e-10, 0.2, 0.3)
    }

    #[test]
    fn stiffness_limit_and_damping_follow_ai_2011() {
        let c = constants();
        assert!((c.stiffness - 2.25 * 62.9 * (0.2 * 1.25e-3_f64).powi(2)).abs() < 1e-18);
        assert!((c.limit_arm - 0.2 * 1.25e-3).abs() < 1e-18);
        assert!((c.damping - 2.0 * 0.3 * (1e-10 * c.stiffness).sqrt()).abs() < 1e-24);
        let free = RollingConstants::new(62.9, 1.25e-3, 1e-10, 0.0, 0.3);
        assert_eq!(free, RollingConstants::default());
        let m = rolling_moment(&free, 1.0, 3.0, 0.0, 1e-5);
        assert_eq!((m.torque, m.spring), (0.0, 0.0));
    }

    #[test]
    fn the_spring_resists_the_relative_rotation_and_slips_at_the_limit() {
        let c = constants();
        let (fn_, dt) = (1e-3, 1e-5);
        // Turning counter-clockwise relative to the partner: the spring pulls back.
        let m = rolling_moment(&c, fn_, 2.0, 0.0, dt);
        assert!(m.spring < 0.0 && m.torque < m.spring);
        assert!((m.spring + c.stiffness * 2.0 * dt).abs() < 1e-20);
        // Far past the limit: held at μ_r R* |F_n|, no dashpot.
        let m = rolling_moment(&c, fn_, 2.0, -1.0, dt);
        assert_eq!(m.spring, -c.limit_arm * fn_);
        assert_eq!(m.torque, m.spring);
        // The partner's view is the exact negative.
        let n = rolling_moment(&c, fn_, -2.0, 1.0, dt);
        assert_eq!((n.torque, n.spring), (-m.torque, -m.spring));
        let a = rolling_moment(&c, fn_, 0.7, 1e-9, dt);
        let b = rolling_moment(&c, fn_, -0.7, -1e-9, dt);
        assert_eq!((a.torque, a.spring), (-b.torque, -b.spring));
        // No contact force, no torque.
        let m = rolling_moment(&c, 0.0, 2.0, 0.0, dt);
        assert_eq!((m.torque, m.spring), (0.0, 0.0));
    }

    /// The model only takes energy: the dashpot's power `M_d ω_r` is never positive,
    /// and the spring never stores more than the elastic spring would have after the
    /// same rotation (the clamp only removes energy).
    #[test]
    fn the_model_never_injects_energy() {
        let c = constants();
        let dt = 1e-5;
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as Real / (1u64 << 53) as Real * 2.0 - 1.0
        };
        let stored = |s: Real| s * s / (2.0 * c.stiffness);
        for _ in 0..10_000 {
            let (fn_, spin, spring) = (1e-3 * (next() + 1.0), 50.0 * next(), 5e-7 * next());
            let m = rolling_moment(&c, fn_, spin, spring, dt);
            let dashpot = m.torque - m.spring;
            assert!(dashpot * spin <= 0.0, "dashpot power {}", dashpot * spin);
            assert!(m.spring.abs() <= c.limit_arm * fn_);
            let elastic = spring - c.stiffness * spin * dt;
            assert!(stored(m.spring) <= stored(elastic) * (1.0 + 1e-12));
        }
    }
}
