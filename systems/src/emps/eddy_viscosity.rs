//! Turbulence closures for the water: an eddy viscosity `ν_t` added to `ν` in the
//! viscous term of eq. 12, in a form that conserves momentum pair by pair.
//!
//! The closures are two, of the strain rate `|S| = √(2 S:S)`, `S = (∇u + ∇uᵀ)/2`
//! (for a shear flow `u(y)`, `|S| = |du/dy|`):
//!
//! - **Smagorinsky**, the sub-particle-scale model of MPS (Gotoh, Shibahara & Sakai
//!   2001, *Coastal Engineering Journal* 43(4)): `ν_t = (C_s Δ)² |S|`, `Δ = l0`.
//! - **Mixing length** (Prandtl), for open channels: `ν_t = ℓ² |S|` with
//!   `ℓ = κ y √(1 − y/h)`, `y` the height above the bed surface and `h` the flow depth
//!   at the particle's abscissa (Nezu & Nakagawa 1993, *Turbulence in open-channel
//!   flows*, eq. 4.23 form). With the shear stress of a uniform flow,
//!   `τ = τ_b (1 − y/h)`, it gives `du/dy = u*/(κ y)`, the log law, over the whole
//!   depth; `ℓ = 0` at and below the bed surface and at the free surface.
//!
//! The velocity gradient of particle `i` is first-order consistent (the corrective
//! matrix of Khayyer & Gotoh 2011 applied to velocity differences):
//!
//! ```text
//! ∇u_i = [Σ_j w_ij r_ij ⊗ r_ij / r²]⁻¹ · Σ_j w_ij (u_j − u_i) ⊗ r_ij / r²
//! ```
//!
//! exact for a linear field wherever the neighbourhood spans the plane (at a free
//! surface too), over the water and the walls (at their own velocities: no-slip).
//!
//! The viscous term becomes
//!
//! ```text
//! a_i = 2d/(λ0 n0) Σ_j ν_ij (u_j − u_i) w(r_ij),   ν_ij = ν + (ν_t,i + ν_t,j)/2
//! ```
//!
//! for water neighbours (symmetric in `i, j`: the pair's forces are opposite), and
//! `ν_ij = ν + ν_t,i` for walls, which take the stress of the water beside them.

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::components::Phase;
use crate::emps::DIMENSIONS;
use crate::kernels::{GradientWeight, NumberDensityWeight};
use crate::neighbors::CellGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::FluidRole;
use crate::real::{Real, Vector};

/// Von Kármán's constant κ of the mixing length and of the log law.
pub const KARMAN: Real = 0.41;

/// A turbulence closure and its constants.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Closure {
    /// `ν_t = (C_s l0)² |S|`.
    Smagorinsky {
        /// `C_s` (0.1–0.2 in MPS; Gotoh et al. 2001 took 0.173).
        coefficient: Real,
    },
    /// `ν_t = (κ y √(1 − y/h))² |S|`.
    MixingLength {
        /// κ (0.41).
        karman: Real,
    },
}

/// The closure of the effect `turbulence` and its scratch: the columns' levels, and
/// each particle's velocity gradient and eddy viscosity at the last viscous pass, in
/// the buffers' order of that pass.
#[derive(Resource, Clone, Debug)]
pub struct Turbulence {
    /// The closure.
    pub closure: Closure,
    /// Particle spacing `l0` (m): the filter width of Smagorinsky's model, the size of
    /// a wall particle.
    pub spacing: Real,
    /// Grain diameter (m): the size of a bed-bound grain.
    pub grain_diameter: Real,
    /// Bed and free surface above each column (the mixing length's `y` and `h`).
    pub columns: Columns,
    /// Velocity gradients (1/s).
    pub gradient: Vec<[[Real; 2]; 2]>,
    /// Eddy viscosities `ν_t` (m²/s).
    pub eddy: Vec<Real>,
}

impl Turbulence {
    /// Adds the viscous term with the closure's eddy viscosity to the water's
    /// acceleration: the levels (for the mixing length), the velocity gradients, the
    /// eddy viscosities, then eq. 12 with `ν + ν_t`.
    #[allow(
        clippy::too_many_arguments,
        reason = "a model over slices names each input"
    )]
    pub fn add_viscous_acceleration(
        &mut self,
        grid: &CellGrid,
        position: &[Vector],
        velocity: &[Vector],
        role: &[FluidRole],
        phase: &[Phase],
        parameters: &crate::emps::EmpsParameters,
        acceleration: &mut [Vector],
    ) {
        let n = position.len();
        self.gradient.resize(n, [[0.0; 2]; 2]);
        self.eddy.resize(n, 0.0);
        if let Closure::MixingLength { .. } = self.closure {
            let (l0, d) = (self.spacing, self.grain_diameter);
            // The bed is the highest wall: floor, weir or bed-bound grain.
            self.columns.measure(
                position,
                role,
                |i| role[i] == FluidRole::Wall,
                |i| position[i].y + 0.5 * if phase[i] == Phase::Solid { d } else { l0 },
            );
        }
        let any_ignored = FluidRole::any_ignored(role);
        let among = |j: usize| !any_ignored || role[j].counts_in_number_density();
        velocity_gradients(
            grid,
            position,
            velocity,
            role,
            parameters.gradient_weight,
            among,
            &mut self.gradient,
        );
        eddy_viscosities(
            self.closure,
            self.spacing,
            position,
            role,
            &self.gradient,
            &self.columns,
            &mut self.eddy,
        );
        add_turbulent_viscous_acceleration(
            grid,
            position,
            velocity,
            role,
            &self.eddy,
            parameters.laplacian_weight,
            parameters.reference.n0_laplacian,
            parameters.reference.lambda0,
            parameters.kinematic_viscosity,
            among,
            acceleration,
        );
    }
}

/// The bed and free-surface levels of each column of width `width` (m) from `x_min`
/// (m), for the mixing length: the top of the highest wall (wall or bed-bound grain)
/// and of the highest water particle of the column. A column past the ends is the
/// nearest end's, or across a periodic seam its image.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Columns {
    /// Left edge (m).
    pub x_min: Real,
    /// Column width (m).
    pub width: Real,
    /// Whether the columns repeat (a periodic domain).
    pub periodic: bool,
    /// Bed surface of each column (m); −∞ without walls.
    pub bed: Vec<Real>,
    /// Free surface of each column (m); −∞ without water.
    pub surface: Vec<Real>,
}

impl Columns {
    /// The column of abscissa `x` (m).
    #[inline]
    pub fn of(&self, x: Real) -> usize {
        self.at(((x - self.x_min) / self.width).floor() as i64)
    }

    /// Column `k` counted from the first, taken at its image across a periodic seam,
    /// else at the nearest end.
    #[inline]
    pub fn at(&self, k: i64) -> usize {
        let n = self.bed.len() as i64;
        if self.periodic {
            k.rem_euclid(n) as usize
        } else {
            k.clamp(0, n - 1) as usize
        }
    }

    /// Fills the levels from the particles: the bed from those for which `bed(i)`,
    /// the surface from the water; `top(i)` is the top of particle `i` (m), its centre
    /// plus half its size.
    pub fn measure(
        &mut self,
        position: &[Vector],
        role: &[FluidRole],
        bed: impl Fn(usize) -> bool,
        top: impl Fn(usize) -> Real,
    ) {
        self.bed.fill(Real::NEG_INFINITY);
        self.surface.fill(Real::NEG_INFINITY);
        for i in 0..position.len() {
            let k = self.of(position[i].x);
            if role[i] == FluidRole::Fluid {
                self.surface[k] = self.surface[k].max(top(i));
            } else if bed(i) {
                self.bed[k] = self.bed[k].max(top(i));
            }
        }
    }

    /// The height above the bed (m) and the depth (m) at `p`; the depth is zero where
    /// the column has no bed or no water.
    #[inline]
    pub fn height_and_depth(&self, p: Vector) -> (Real, Real) {
        let k = self.of(p.x);
        let depth = self.surface[k] - self.bed[k];
        if depth.is_finite() && depth > 0.0 {
            (p.y - self.bed[k], depth)
        } else {
            (0.0, 0.0)
        }
    }
}

/// The mixing length `κ y √(1 − y/h)` (m), zero outside `0 < y < h`.
#[inline]
pub fn mixing_length(karman: Real, height: Real, depth: Real) -> Real {
    if height > 0.0 && height < depth {
        karman * height * (1.0 - height / depth).sqrt()
    } else {
        0.0
    }
}

/// `|S| = √(2 S:S)` (1/s) of a velocity gradient `g` (`g[a][b] = ∂u_a/∂x_b`).
#[inline]
pub fn strain_rate(g: [[Real; 2]; 2]) -> Real {
    let shear = 0.5 * (g[0][1] + g[1][0]);
    (2.0 * (g[0][0] * g[0][0] + g[1][1] * g[1][1] + 2.0 * shear * shear)).sqrt()
}

/// The first-order consistent velocity gradient of every water particle
/// (`[[∂u/∂x, ∂u/∂y], [∂v/∂x, ∂v/∂y]]`, 1/s; zero for the others, and where the
/// neighbourhood does not span the plane), over the neighbours that `among` keeps
/// within the gradient radius.
pub fn velocity_gradients(
    grid: &CellGrid,
    position: &[Vector],
    velocity: &[Vector],
    role: &[FluidRole],
    weight: GradientWeight,
    among: impl Fn(usize) -> bool + Sync,
    gradient: &mut [[[Real; 2]; 2]],
) {
    gradient
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, g)| {
            *g = if role[i] == FluidRole::Fluid {
                velocity_gradient_of(grid, position, velocity, weight, &among, i)
            } else {
                [[0.0; 2]; 2]
            };
        });
}

/// The velocity gradient of particle `i` ([`velocity_gradients`]).
#[inline]
pub fn velocity_gradient_of(
    grid: &CellGrid,
    position: &[Vector],
    velocity: &[Vector],
    weight: GradientWeight,
    among: impl Fn(usize) -> bool,
    i: usize,
) -> [[Real; 2]; 2] {
    let ui = velocity[i];
    // Σ w r⊗r/r² and Σ w (u_j − u_i)⊗r/r².
    let (mut m, mut d) = ([[0.0; 2]; 2], [[0.0; 2]; 2]);
    grid.for_each_weighted_neighbor(
        position,
        i,
        weight.re,
        &among,
        crate::kernels::in_bulk(|r2| weight.weight_over_squared(r2)),
        |j, r, w| {
            let du = velocity[j] - ui;
            let (r, du) = ([r.x, r.y], [du.x, du.y]);
            for a in 0..2 {
                for b in 0..2 {
                    m[a][b] += w * r[a] * r[b];
                    d[a][b] += w * du[a] * r[b];
                }
            }
        },
    );
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let trace = m[0][0] + m[1][1];
    let mut g = [[0.0; 2]; 2];
    // A neighbourhood on a line (or none): no gradient rather than a wild one.
    if det.partial_cmp(&(1e-3 * trace * trace)) != Some(std::cmp::Ordering::Greater) {
        return g;
    }
    let inverse = [
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ];
    for a in 0..2 {
        for b in 0..2 {
            g[a][b] = d[a][0] * inverse[0][b] + d[a][1] * inverse[1][b];
        }
    }
    g
}

/// The eddy viscosity (m²/s) of every water particle from its velocity gradient:
/// the closure's `ν_t`, zero for the others.
pub fn eddy_viscosities(
    closure: Closure,
    spacing: Real,
    position: &[Vector],
    role: &[FluidRole],
    gradient: &[[[Real; 2]; 2]],
    columns: &Columns,
    eddy: &mut [Real],
) {
    eddy.par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, nu)| {
            *nu = if role[i] == FluidRole::Fluid {
                eddy_viscosity_of(closure, spacing, position[i], gradient[i], columns)
            } else {
                0.0
            };
        });
}

/// The closure's `ν_t` (m²/s) of a water particle at `p` with velocity gradient
/// `gradient`.
#[inline]
pub fn eddy_viscosity_of(
    closure: Closure,
    spacing: Real,
    p: Vector,
    gradient: [[Real; 2]; 2],
    columns: &Columns,
) -> Real {
    let length = match closure {
        Closure::Smagorinsky { coefficient } => coefficient * spacing,
        Closure::MixingLength { karman } => {
            let (height, depth) = columns.height_and_depth(p);
            mixing_length(karman, height, depth)
        }
    };
    length * length * strain_rate(gradient)
}

/// Adds the viscous term with the eddy viscosity (m/s², see the module's table) to
/// the acceleration of every water particle, over the neighbours that `among` keeps
/// within the Laplacian radius.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn add_turbulent_viscous_acceleration(
    grid: &CellGrid,
    position: &[Vector],
    velocity: &[Vector],
    role: &[FluidRole],
    eddy: &[Real],
    weight: NumberDensityWeight,
    n0_laplacian: Real,
    lambda0: Real,
    kinematic_viscosity: Real,
    among: impl Fn(usize) -> bool + Sync,
    acceleration: &mut [Vector],
) {
    let factor = 2.0 * DIMENSIONS / (lambda0 * n0_laplacian);
    acceleration
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, a)| {
            if role[i] != FluidRole::Fluid {
                return;
            }
            let (ui, nu_i) = (velocity[i], eddy[i]);
            let mut sum = Vector::ZERO;
            grid.for_each_weighted_neighbor(
                position,
                i,
                weight.re,
                &among,
                |block: &mut [Real]| weight.single_precision_weights_of_squared(block),
                |j, _, w| {
                    let pair = if role[j] == FluidRole::Fluid {
                        0.5 * (nu_i + eddy[j])
                    } else {
                        nu_i
                    };
                    sum += (velocity[j] - ui) * (w * (kinematic_viscosity + pair));
                },
            );
            *a += sum * factor;
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::reference::ReferenceDensities;

    /// A square lattice of spacing `l0`, `n × n`, sorted into `grid`.
    fn lattice(l0: Real, n: usize, grid: &mut CellGrid) -> Vec<Vector> {
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                pos.push(Vector::new(i as Real * l0, j as Real * l0));
            }
        }
        let order = grid.build(&pos).to_vec();
        order.iter().map(|&k| pos[k as usize]).collect()
    }

    #[test]
    fn the_gradient_of_a_linear_field_is_exact_even_at_an_edge() {
        let l0 = 0.01;
        let weight = GradientWeight { re: 2.1 * l0 };
        let mut grid = CellGrid::new(Vector::splat(-0.02), Vector::splat(0.12), weight.re, 0.0);
        let pos = lattice(l0, 10, &mut grid);
        let field = |p: Vector| Vector::new(0.3 + 2.0 * p.x + 5.0 * p.y, -p.x + 0.5 * p.y);
        let velocity: Vec<Vector> = pos.iter().map(|&p| field(p)).collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let mut gradient = vec![[[0.0; 2]; 2]; pos.len()];
        velocity_gradients(
            &grid,
            &pos,
            &velocity,
            &role,
            weight,
            |_| true,
            &mut gradient,
        );
        for g in &gradient {
            for (a, row) in [[2.0, 5.0], [-1.0, 0.5]].iter().enumerate() {
                for b in 0..2 {
                    assert!((g[a][b] - row[b]).abs() < 1e-9, "{g:?}");
                }
            }
        }
        // Simple shear: |S| = |du/dy|.
        assert!((strain_rate([[0.0, 3.0], [0.0, 0.0]]) - 3.0).abs() < 1e-15);
    }

    #[test]
    fn the_mixing_length_vanishes_at_the_bed_and_the_surface() {
        assert_eq!(mixing_length(KARMAN, 0.0, 0.05), 0.0);
        assert_eq!(mixing_length(KARMAN, 0.05, 0.05), 0.0);
        assert_eq!(mixing_length(KARMAN, -0.01, 0.05), 0.0);
        let l = mixing_length(KARMAN, 0.01, 0.05);
        assert!((l - 0.41 * 0.01 * 0.8f64.sqrt()).abs() < 1e-15);
    }

    /// With a uniform eddy viscosity the term is `(ν + ν_t) ∇²u`: for `u = (y², 0)`
    /// on a full lattice, `2 (ν + ν_t)` along x; and the pair forces of water with
    /// unequal `ν_t` are opposite, so the water's momentum is kept to round-off.
    #[test]
    fn the_turbulent_term_is_the_laplacian_scaled_and_conserves_momentum() {
        let l0 = 0.01;
        let w = NumberDensityWeight { re: 3.1 * l0 };
        let refs = ReferenceDensities::square_lattice(
            l0,
            NumberDensityWeight { re: 2.1 * l0 },
            GradientWeight { re: 2.1 * l0 },
            w,
        );
        let mut grid = CellGrid::new(Vector::splat(-0.02), Vector::splat(0.12), w.re, 0.0);
        let pos = lattice(l0, 11, &mut grid);
        let velocity: Vec<Vector> = pos.iter().map(|p| Vector::new(p.y * p.y, 0.0)).collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let (nu, nu_t) = (1e-6, 3e-4);
        let mut a = vec![Vector::ZERO; pos.len()];
        let eddy = vec![nu_t; pos.len()];
        add_turbulent_viscous_acceleration(
            &grid,
            &pos,
            &velocity,
            &role,
            &eddy,
            w,
            refs.n0_laplacian,
            refs.lambda0,
            nu,
            |_| true,
            &mut a,
        );
        let centre = pos
            .iter()
            .position(|p| (*p - Vector::splat(0.05)).length() < 1e-9)
            .unwrap();
        let expected = 2.0 * (nu + nu_t);
        assert!(
            (a[centre].x / expected - 1.0).abs() < 1e-6,
            "{}",
            a[centre].x
        );
        // Unequal eddy viscosities, a rough field: Σ a = 0.
        let eddy: Vec<Real> = (0..pos.len()).map(|k| 1e-4 * (1 + k % 7) as Real).collect();
        let velocity: Vec<Vector> = (0..pos.len())
            .map(|k| Vector::new((k as Real * 0.37).sin(), (k as Real * 0.11).cos()))
            .collect();
        let mut a = vec![Vector::ZERO; pos.len()];
        add_turbulent_viscous_acceleration(
            &grid,
            &pos,
            &velocity,
            &role,
            &eddy,
            w,
            refs.n0_laplacian,
            refs.lambda0,
            nu,
            |_| true,
            &mut a,
        );
        let (sum, size) = a
            .iter()
            .fold((Vector::ZERO, 0.0), |(s, m), a| (s + *a, m + a.length()));
        assert!(sum.length() < 1e-12 * size, "{sum} against {size}");
    }

    #[test]
    fn columns_find_the_bed_and_surface_above_each_abscissa() {
        let mut columns = Columns {
            x_min: 0.0,
            width: 0.01,
            periodic: true,
            bed: vec![0.0; 2],
            surface: vec![0.0; 2],
        };
        let position = [
            Vector::new(0.005, 0.0),
            Vector::new(0.005, 0.05),
            Vector::new(0.015, 0.01),
            Vector::new(0.025, 0.08),
        ];
        let role = [
            FluidRole::Wall,
            FluidRole::Fluid,
            FluidRole::Wall,
            FluidRole::Fluid,
        ];
        columns.measure(
            &position,
            &role,
            |i| role[i] == FluidRole::Wall,
            |i| position[i].y + 0.005,
        );
        assert_eq!(columns.bed, vec![0.005, 0.015]);
        // The water at x = 0.025 is column 0's image.
        assert_eq!(columns.surface, vec![0.085, Real::NEG_INFINITY]);
        let (height, depth) = columns.height_and_depth(Vector::new(0.002, 0.03));
        assert!((height - 0.025).abs() < 1e-15 && (depth - 0.08).abs() < 1e-15);
        assert_eq!(
            columns.height_and_depth(Vector::new(0.012, 0.03)),
            (0.0, 0.0)
        );
    }
}
