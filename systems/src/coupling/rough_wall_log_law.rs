//! The fluid velocity at a released grain near the bed from the rough-wall log law
//! with the bed's own shear (plug-in `rough_wall_fluid_velocity`; not in the paper).
//!
//! At `l0 = d` the E-MPS water near the bed runs at about half the log law's speed
//! (docs/validation.md: 0.52–0.58 of it within 7.5 mm of the bed in the periodic
//! channel, its agitation viscosity), while its momentum balance, and so the bed
//! shear that `WallReaction` gives the bed-bound grains, is right. A grain rolling
//! or hopping over the bed then feels a slip against water slower than a real flow
//! of the same bed shear has there. This model takes the bed-tangential fluid
//! velocity at a released grain whose centre lies within `max_height` of the bed
//! surface from the rough-wall law, with the shear velocity of the bed beneath it:
//!
//! ```text
//! u_t = (u*/κ) ln(30 z / k_s)   (0 for z ≤ k_s/30),   u* = √(|τ| / ρ),   κ = 0.41
//! τ_k = Σ_{g in column k} F̄_g / (w b)            (w = d the column, b = d the slab)
//! τ̄_k ← τ̄_k + (τ_k − τ̄_k) min(1, Δt/T)           (T = filter_s)
//! τ   = mean of τ̄ over the 2m + 1 columns around the grain   (m = half_width)
//! ```
//!
//! `z` (m) is the height of the grain's centre above the bed surface (the tops of the
//! bed-bound grains, the origin of the channel's measured profile), `F̄_g` (N) each
//! bed-bound grain's filtered wall reaction along the bed ([`super::BedReaction`]),
//! so that `τ` is the local bed shear that the flow exerts (Pa). `u_t` points along
//! the bed in the direction of `τ`; the bed-normal part of the sampled velocity
//! (eq. 19) is kept. Above `max_height`, and where the columns have no bed, the
//! sampled velocity stands. Under still water `τ` is zero and so is `u_t`.
//!
//! Why the second filter and the mean over columns: the grain-scale reaction
//! carries the E-MPS pressure's noise (a standard deviation many times its mean per
//! grain), and five columns filtered over the reaction's 0.02 s still changed sign
//! from step to step, so that the law's velocity flipped with it and threw the
//! released grains' summed force between −34 and +49 Pa around a mean of 6 Pa (the
//! bedload channel's transient, printed every 5 ms). The mean flow's shear changes
//! over the flow's time and length scales, not the grain's.
//!
//! The bed shear is that of the bed-bound grains of the previous step (their
//! filtered reaction), not of the released grains: a grain driven faster does not
//! raise its own forcing, and the water it slows (through `fluid_force_reaction`)
//! lowers the bed's. The grain is taken fully exposed (Schiller–Naumann on its whole
//! projected area at its centre's velocity); a grain sitting in a pocket of the bed
//! is not sheltered by this model.

use crate::emps::eddy_viscosity::Columns;
use crate::real::{Real, Vector};

/// Von Kármán's constant.
pub const VON_KARMAN: Real = 0.41;

/// The law's constants and the filtered bed shear of each column (checkpointed).
#[derive(
    bevy_ecs::prelude::Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize,
)]
pub struct RoughWallVelocity {
    /// Equivalent sand roughness `k_s` (m).
    pub roughness_height: Real,
    /// Largest height of a grain's centre above the bed surface (m) at which the law
    /// replaces the sampled velocity.
    pub max_height: Real,
    /// Water density `ρ` (kg/m³).
    pub fluid_density: Real,
    /// Time constant `T` of the columns' shear filter (s).
    pub filter_s: Real,
    /// Columns either side of a grain's own in the mean (`m`).
    pub half_width: usize,
    /// Filtered bed shear of each column (Pa, a vector along the bed).
    pub filtered_shear: Vec<Vector>,
    /// This step's bed shear of each column (Pa): scratch.
    #[serde(skip)]
    pub column_shear: Vec<Vector>,
}

/// The log law's velocity (m/s) at height `z` (m) over a rough bed of roughness
/// `k_s` (m) under shear velocity `u_star` (m/s); zero at and below `k_s/30`.
pub fn log_law_velocity(u_star: Real, z: Real, roughness_height: Real) -> Real {
    let argument = 30.0 * z / roughness_height;
    if argument > 1.0 {
        u_star / VON_KARMAN * argument.ln()
    } else {
        0.0
    }
}

/// Sums each bed-bound grain's reaction `force[g]` (N) into its column, per unit bed
/// area `w b` (`b` = `slab_width`, m): the bed shear of each column (Pa). In grain
/// order, so the sums are the same for any thread count.
pub fn column_bed_shear(
    columns: &Columns,
    position_of: impl Fn(usize) -> Option<Vector>,
    force: &[Vector],
    slab_width: Real,
    out: &mut Vec<Vector>,
) {
    out.clear();
    out.resize(columns.bed.len(), Vector::ZERO);
    if out.is_empty() {
        return;
    }
    let area = columns.width * slab_width;
    for (g, &f) in force.iter().enumerate() {
        if let Some(p) = position_of(g) {
            out[columns.of(p.x)] += f / area;
        }
    }
}

/// The bed shear (Pa) at abscissa `x`: the mean of the `2 half_width + 1` columns
/// around it (taken across a periodic seam, else at the nearest end).
pub fn local_bed_shear(
    columns: &Columns,
    column_shear: &[Vector],
    half_width: usize,
    x: Real,
) -> Vector {
    if column_shear.is_empty() {
        return Vector::ZERO;
    }
    let k = ((x - columns.x_min) / columns.width).floor() as i64;
    let m = half_width as i64;
    let sum = (-m..=m).fold(Vector::ZERO, |s, o| s + column_shear[columns.at(k + o)]);
    sum / (2 * m + 1) as Real
}

impl RoughWallVelocity {
    /// Takes this step's shear of the columns (`column_shear`, filled by
    /// [`column_bed_shear`]) into the filtered one over a step `dt` (s); a change of
    /// the number of columns restarts the filter from this step's shear.
    pub fn filter(&mut self, dt: Real) {
        if self.filtered_shear.len() != self.column_shear.len() {
            self.filtered_shear.clone_from(&self.column_shear);
            return;
        }
        let relax = if self.filter_s > 0.0 {
            (dt / self.filter_s).min(1.0)
        } else {
            1.0
        };
        for (mean, &now) in self.filtered_shear.iter_mut().zip(&self.column_shear) {
            *mean += (now - *mean) * relax;
        }
    }

    /// The fluid velocity (m/s) at a released grain at `position` whose sampled
    /// velocity is `sampled`, over a bed of surface `columns` whose unit normal there
    /// is `normal`: the law's along the bed within `max_height`, else `sampled`.
    pub fn fluid_velocity(
        &self,
        columns: &Columns,
        normal: Vector,
        position: Vector,
        sampled: Vector,
    ) -> Vector {
        let bed = columns.bed[columns.of(position.x)];
        let z = position.y - bed;
        if !bed.is_finite() || z > self.max_height {
            return sampled;
        }
        let shear = local_bed_shear(columns, &self.filtered_shear, self.half_width, position.x);
        let tangent = Vector::new(normal.y, -normal.x);
        let along = shear.dot(tangent);
        let u_star = (along.abs() / self.fluid_density).sqrt();
        let speed = log_law_velocity(u_star, z, self.roughness_height);
        normal * sampled.dot(normal) + tangent * speed.copysign(along)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat_bed(columns: usize, width: Real, top: Real) -> Columns {
        Columns {
            x_min: 0.0,
            width,
            periodic: true,
            bed: vec![top; columns],
            surface: vec![top + 0.05; columns],
        }
    }

    /// The law against its closed form: at `z = k_s` it is `(u*/κ) ln 30`, and it is
    /// zero at `k_s/30`.
    #[test]
    fn the_log_law_at_the_roughness_height_and_its_origin() {
        let (u_star, ks) = (0.1, 0.0125);
        let at_ks = log_law_velocity(u_star, ks, ks);
        assert!((at_ks - 0.1 / 0.41 * (30.0 as Real).ln()).abs() < 1e-15);
        assert!((at_ks - 0.829_560).abs() < 1e-6, "{at_ks}");
        assert_eq!(log_law_velocity(u_star, ks / 30.0, ks), 0.0);
        assert_eq!(log_law_velocity(u_star, 0.0, ks), 0.0);
    }

    /// A uniform bed shear τ on a flat periodic bed: the columns' shear is τ, the
    /// velocity at a grain 2.5 mm above the bed is the law's with u* = √(τ/ρ) along
    /// the flow, the bed-normal part of the sample is kept, a grain above the height
    /// keeps its sample, and with the shear reversed the velocity is too.
    #[test]
    fn a_grain_near_the_bed_takes_the_law_of_the_bed_shear_beneath_it() {
        let d = 0.005;
        let columns = flat_bed(40, d, 0.02);
        // One surface grain per column, each carrying τ d² of a τ = 20 Pa bed (N, the
        // slab width d), and grains below them carrying nothing.
        let tau = 20.0;
        let mut positions = Vec::new();
        let mut force = Vec::new();
        for k in 0..40 {
            let x = (k as Real + 0.5) * d;
            positions.push(Vector::new(x, 0.0175));
            force.push(Vector::new(tau * d * d, 0.0));
            positions.push(Vector::new(x, 0.0125));
            force.push(Vector::ZERO);
        }
        let mut law = RoughWallVelocity {
            roughness_height: 2.5 * d,
            max_height: 2.0 * d,
            fluid_density: 1000.0,
            filter_s: 0.5,
            half_width: 5,
            filtered_shear: Vec::new(),
            column_shear: Vec::new(),
        };
        column_bed_shear(
            &columns,
            |g| Some(positions[g]),
            &force,
            d,
            &mut law.column_shear,
        );
        for s in &law.column_shear {
            assert!((s.x - tau).abs() < 1e-12 && s.y == 0.0, "{s}");
        }
        // The first step starts the filter at the step's shear.
        law.filter(1e-4);
        assert_eq!(law.filtered_shear, law.column_shear);
        let sampled = Vector::new(0.3, -0.02);
        let at = Vector::new(0.1, 0.02 + 0.0025);
        let u = law.fluid_velocity(&columns, Vector::Y, at, sampled);
        let expected =
            (20.0 as Real / 1000.0).sqrt() / 0.41 * (30.0 * 0.0025 / 0.0125 as Real).ln();
        assert!((u.x - expected).abs() < 1e-12, "{u} against {expected}");
        assert!((expected - 0.6181).abs() < 1e-4, "{expected}");
        assert_eq!(u.y, -0.02);
        // Above the law's height the sample stands.
        let high = Vector::new(0.1, 0.02 + 0.011);
        assert_eq!(
            law.fluid_velocity(&columns, Vector::Y, high, sampled),
            sampled
        );
        // Reversed shear, reversed velocity.
        for s in &mut law.filtered_shear {
            *s = -*s;
        }
        let back = law.fluid_velocity(&columns, Vector::Y, at, sampled);
        assert!((back.x + expected).abs() < 1e-12, "{back}");
        // Still water: no shear, no tangential velocity.
        for s in &mut law.filtered_shear {
            *s = Vector::ZERO;
        }
        assert_eq!(law.fluid_velocity(&columns, Vector::Y, at, sampled).x, 0.0);
    }

    /// The local shear is the mean of `2m + 1` columns, across the seam: a shear in
    /// one column only is seen, a fifth of it with m = 2, from two columns away on the
    /// other side, and not from three; with m = 0 a column is its own.
    #[test]
    fn the_local_shear_averages_its_columns_across_the_seam() {
        let columns = flat_bed(10, 1.0, 0.0);
        let mut shear = vec![Vector::ZERO; 10];
        shear[0] = Vector::new(5.0, 0.0);
        assert_eq!(
            local_bed_shear(&columns, &shear, 2, 8.5),
            Vector::new(1.0, 0.0)
        );
        assert_eq!(local_bed_shear(&columns, &shear, 2, 7.5), Vector::ZERO);
        assert_eq!(
            local_bed_shear(&columns, &shear, 2, 1.5),
            Vector::new(1.0, 0.0)
        );
        assert_eq!(
            local_bed_shear(&columns, &shear, 0, 0.5),
            Vector::new(5.0, 0.0)
        );
    }

    /// The filter relaxes each column towards the step's shear by `Δt/T`: from 0 to
    /// 10 Pa over `Δt = T/4`, a quarter of the way.
    #[test]
    fn the_columns_shear_relaxes_by_dt_over_t() {
        let mut law = RoughWallVelocity {
            filter_s: 0.4,
            filtered_shear: vec![Vector::ZERO; 3],
            column_shear: vec![Vector::new(10.0, 0.0); 3],
            ..Default::default()
        };
        law.filter(0.1);
        for s in &law.filtered_shear {
            assert!((s.x - 2.5).abs() < 1e-12, "{s}");
        }
    }
}
