//! Corrected pressure gradient: the corrective matrix of Khayyer & Gotoh (2011),
//! applied to eq. 11 pair by pair and symmetrised so that every pair force stays equal
//! and opposite (as Bonet & Lok 1999 symmetrise the corrected kernel gradient in SPH).
//!
//! - corrective matrix: `A_i = d/ng0 Σ_j wg(r_ij) e_ij ⊗ e_ij`, `e_ij = r_ij/|r_ij|`,
//!   over the pressure-carrying neighbours (each weighted by its wall presence). On the
//!   full square lattice `A_i = I`;
//! - normalisation: [`CorrectionForm::Matrix`] `L_i = A_i⁻¹ d/ng0` (Khayyer & Gotoh),
//!   or [`CorrectionForm::Isotropic`] `L_i = (d / tr A_i) d/ng0 I`, its isotropic
//!   part: eq. 11 with the particle's own `ng_i = Σ_j wg(r_ij)` in place of `ng0`;
//! - gradient: `⟨∇P⟩_i = Σ_{j≠i} (L_i + L_j)/2 · (P_j + P_i) r_ij wg(r_ij)/|r_ij|²`.
//!
//! Why: the stress that eq. 11's pair forces transmit (their virial) is `P A` rather
//! than `P`, and a settled, disordered packing has `A` 2–4 % above `I`. Still water then
//! holds its weight with an equation-of-state pressure a few per cent below `ρ g h`
//! (physics.md). With `L` the transmitted stress is `P` whatever the packing. The
//! matrix form makes the gradient of a linear field exact wherever the neighbourhood is
//! point-symmetric, on any lattice (first-order consistent); the isotropic form only
//! where the neighbourhood is also isotropic. Both keep the repulsive `(P_i + P_j)` of
//! eq. 11 that holds particles apart (the difference form `P_j − P_i` lets them pair).
//!
//! What the still tank shows (tests/hydrostatic.rs,
//! tools/studies/still_tank_gradient.ron): the isotropic form settles to `ρ g h` within
//! a fraction of a per cent. The matrix form removes the shear rigidity that the
//! packing's anisotropy gives eq. 11 as well, so nothing but the (tiny) viscosity damps
//! the start-up motion: at an instant its pressure through the depth is within 1–2 % of
//! `ρ g h`, but the bottom probe's mean over a second wanders by a few per cent for
//! seconds (3.9 % low over 2–3 s).
//!
//! Where `A_i` is nearly singular (the free surface, a splash, a lone particle) its
//! inverse would amplify a one-sided sum; there `L_i` falls back to eq. 11's `d/ng0`.
//! The criterion is the smaller eigenvalue of `A_i`: a particle at the free surface has
//! about half its neighbourhood, so its `A_i` has an eigenvalue near 0.6.

use rayon::prelude::*;

use crate::emps::DIMENSIONS;
use crate::emps::oochi2010_pressure::{GradientNormalisation, for_each_pressure_neighbor};
use crate::kernels::GradientWeight;
use crate::neighbors::CellGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::particles::FluidRole;
use crate::real::{Matrix, Real, Vector};

/// Smaller eigenvalue of a symmetric 2×2 matrix.
#[inline]
pub fn smaller_eigenvalue(m: Matrix) -> Real {
    let (a, b, c) = (m.x_axis.x, m.x_axis.y, m.y_axis.y);
    let half_gap = 0.5 * (a - c);
    0.5 * (a + c) - (half_gap * half_gap + b * b).sqrt()
}

/// Which part of the corrective matrix normalises the gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CorrectionForm {
    /// `L_i = (d / tr A_i) d/ng0 I`: the local `ng_i` in place of `ng0`.
    Isotropic,
    /// `L_i = A_i⁻¹ d/ng0`: first-order consistent (Khayyer & Gotoh 2011).
    Matrix,
}

/// Writes `L_i` (1, the normalisation of the pair sum) for every pressure-carrying
/// particle; other slots get eq. 11's `d/ng0 I`. The correction applies only where
/// the smaller eigenvalue of `A_i` is at least `min_eigenvalue` (0 < it ≤ 1).
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn corrective_matrices(
    grid: &CellGrid,
    position: &[Vector],
    role: &[FluidRole],
    wall_presence: &[Real],
    weight: GradientWeight,
    ng0: Real,
    form: CorrectionForm,
    min_eigenvalue: Real,
    normalisation: &mut [Matrix],
) {
    let reference = DIMENSIONS / ng0;
    normalisation
        .par_iter_mut()
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(i, l)| {
            *l = Matrix::from_diagonal(Vector::splat(reference));
            if !role[i].carries_pressure() {
                return;
            }
            let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
            for_each_pressure_neighbor(grid, position, role, weight, i, |j, offset, w_over_r2| {
                // wg e⊗e = (wg / r²) r⊗r
                let s = wall_presence[j] * w_over_r2;
                xx += s * offset.x * offset.x;
                xy += s * offset.x * offset.y;
                yy += s * offset.y * offset.y;
            });
            let a = Matrix::from_cols(Vector::new(xx, xy), Vector::new(xy, yy)) * reference;
            if smaller_eigenvalue(a) >= min_eigenvalue {
                *l = match form {
                    CorrectionForm::Matrix => a.inverse() * reference,
                    CorrectionForm::Isotropic => Matrix::from_diagonal(Vector::splat(
                        DIMENSIONS / (a.x_axis.x + a.y_axis.y) * reference,
                    )),
                };
            }
        });
}

/// The symmetrised corrective normalisation: `⟨∇P⟩_i = Σ_j (L_i + L_j)/2 · t_ij`.
pub struct CorrectiveNormalisation<'a> {
    /// `L` of every particle, from [`corrective_matrices`].
    pub matrices: &'a [Matrix],
    /// Rest density `ρ0` (kg/m³).
    pub rest_density: Real,
}

impl GradientNormalisation for CorrectiveNormalisation<'_> {
    /// `(Σ_j t_ij, Σ_j L_j t_ij)`: `L_i` is applied once, after the sum.
    type Sum = (Vector, Vector);

    #[inline]
    fn add(&self, sum: &mut Self::Sum, j: usize, term: Vector) {
        sum.0 += term;
        sum.1 += self.matrices[j] * term;
    }

    #[inline]
    fn acceleration(&self, i: usize, sum: Self::Sum) -> Vector {
        (self.matrices[i] * sum.0 + sum.1) * (-0.5 / self.rest_density)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emps::oochi2010_pressure::{ReferenceNormalisation, pressure_acceleration};
    use crate::emps::reference::square_lattice_sum;
    use crate::kernels::Weight;

    const L0: Real = 0.01;

    /// A lattice with spacings `(hx, hy)`, 9 × 9 points around the origin, sorted
    /// into its grid; returns the grid, positions and the slot of the centre.
    fn lattice(hx: Real, hy: Real) -> (CellGrid, Vec<Vector>, usize) {
        let mut pos = Vec::new();
        for i in -4..=4 {
            for j in -4..=4 {
                pos.push(Vector::new(i as Real * hx, j as Real * hy));
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.06), Vector::splat(0.06), 2.1 * L0, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let centre = pos.iter().position(|x| x.length() < 1e-12).unwrap();
        (grid, pos, centre)
    }

    fn gradient_at_centre(hx: Real, hy: Real, form: Option<CorrectionForm>) -> (Vector, Vector) {
        let weight = GradientWeight { re: 2.1 * L0 };
        let ng0 = square_lattice_sum(L0, weight.re, |r| weight.weight(r));
        let (grid, pos, centre) = lattice(hx, hy);
        let slope = Vector::new(300.0, -9810.0); // Pa/m
        let p: Vec<Real> = pos.iter().map(|x| 3000.0 + slope.dot(*x)).collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let presence = vec![1.0; pos.len()];
        let mut acc = vec![Vector::ZERO; pos.len()];
        if let Some(form) = form {
            let mut l = vec![Matrix::IDENTITY; pos.len()];
            corrective_matrices(
                &grid, &pos, &role, &presence, weight, ng0, form, 0.8, &mut l,
            );
            let norm = CorrectiveNormalisation {
                matrices: &l,
                rest_density: 1.0,
            };
            pressure_acceleration(&grid, &pos, &role, &presence, &p, weight, &norm, &mut acc);
        } else {
            let norm = ReferenceNormalisation::new(ng0, 1.0);
            pressure_acceleration(&grid, &pos, &role, &presence, &p, weight, &norm, &mut acc);
        }
        (-acc[centre], slope)
    }

    #[test]
    fn the_matrix_is_the_identity_on_the_reference_lattice() {
        let weight = GradientWeight { re: 2.1 * L0 };
        let ng0 = square_lattice_sum(L0, weight.re, |r| weight.weight(r));
        let (grid, pos, centre) = lattice(L0, L0);
        let role = vec![FluidRole::Fluid; pos.len()];
        let mut l = vec![Matrix::ZERO; pos.len()];
        let expected = Matrix::from_diagonal(Vector::splat(DIMENSIONS / ng0));
        for form in [CorrectionForm::Isotropic, CorrectionForm::Matrix] {
            corrective_matrices(
                &grid,
                &pos,
                &role,
                &vec![1.0; pos.len()],
                weight,
                ng0,
                form,
                0.8,
                &mut l,
            );
            assert!(l[centre].abs_diff_eq(expected, 1e-12 * expected.x_axis.x));
        }
        // A corner of the 9 × 9 block sees a quarter of a neighbourhood: it keeps eq. 11.
        let corner = pos
            .iter()
            .position(|x| (*x - Vector::splat(4.0 * L0)).length() < 1e-12)
            .unwrap();
        assert_eq!(l[corner], expected);
    }

    /// A linear pressure field on distorted lattices: eq. 11 gets its gradient wrong by
    /// several per cent. On a uniformly compressed square lattice (`A` isotropic) both
    /// corrected forms get it exact (to rounding); on one stretched by 8 % in x and
    /// squeezed by 5 % in y only the matrix form does.
    #[test]
    fn the_corrected_gradient_of_a_linear_field_is_exact_on_distorted_lattices() {
        let error = |hx, hy, form| {
            let (gradient, slope) = gradient_at_centre(hx, hy, form);
            (gradient - slope).length() / slope.length()
        };
        let (isotropic, matrix) = (
            Some(CorrectionForm::Isotropic),
            Some(CorrectionForm::Matrix),
        );
        let compressed = 0.96 * L0;
        let paper = error(compressed, compressed, None);
        println!(
            "compressed lattice, relative error: eq. 11 {paper:.4}, isotropic {:.2e}, matrix {:.2e}",
            error(compressed, compressed, isotropic),
            error(compressed, compressed, matrix)
        );
        assert!(paper > 0.03, "eq. 11 error {paper}");
        assert!(error(compressed, compressed, isotropic) < 1e-10);
        assert!(error(compressed, compressed, matrix) < 1e-10);
        let (hx, hy) = (1.08 * L0, 0.95 * L0);
        println!(
            "stretched lattice, relative error: eq. 11 {:.4}, isotropic {:.4}, matrix {:.2e}",
            error(hx, hy, None),
            error(hx, hy, isotropic),
            error(hx, hy, matrix)
        );
        assert!(error(hx, hy, None) > 0.03);
        assert!(error(hx, hy, matrix) < 1e-10);
        // On the reference lattice every form returns the exact gradient.
        for form in [None, isotropic, matrix] {
            assert!(error(L0, L0, form) < 1e-10);
        }
    }

    /// Pair forces are equal and opposite: the accelerations of a free, disordered
    /// cloud of equal masses sum to zero (to rounding), though each `L_i` differs.
    #[test]
    fn the_corrected_pair_forces_conserve_momentum() {
        let weight = GradientWeight { re: 2.1 * L0 };
        let ng0 = square_lattice_sum(L0, weight.re, |r| weight.weight(r));
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut random = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as Real / (1u64 << 53) as Real - 0.5
        };
        let mut pos = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                let jitter = Vector::new(random(), random()) * 0.3 * L0;
                pos.push(Vector::new(i as Real, j as Real) * L0 + jitter);
            }
        }
        let mut grid = CellGrid::new(Vector::splat(-0.02), Vector::splat(0.14), weight.re, 0.0);
        let order = grid.build(&pos).to_vec();
        let pos: Vec<Vector> = order.iter().map(|&k| pos[k as usize]).collect();
        let p: Vec<Real> = pos
            .iter()
            .map(|x| 2000.0 + 500.0 * random() - 9810.0 * x.y)
            .collect();
        let role = vec![FluidRole::Fluid; pos.len()];
        let presence = vec![1.0; pos.len()];
        for form in [CorrectionForm::Isotropic, CorrectionForm::Matrix] {
            let mut l = vec![Matrix::ZERO; pos.len()];
            corrective_matrices(
                &grid, &pos, &role, &presence, weight, ng0, form, 0.8, &mut l,
            );
            let corrected = l
                .iter()
                .filter(|m| (m.x_axis.x - DIMENSIONS / ng0).abs() > 1e-6 * DIMENSIONS / ng0)
                .count();
            assert!(
                corrected > 80,
                "only {corrected} of 144 particles were corrected"
            );
            let mut acc = vec![Vector::ZERO; pos.len()];
            let norm = CorrectiveNormalisation {
                matrices: &l,
                rest_density: 1000.0,
            };
            pressure_acceleration(&grid, &pos, &role, &presence, &p, weight, &norm, &mut acc);
            let total: Vector = acc.iter().copied().sum();
            let scale: Real = acc.iter().map(|a| a.length()).sum();
            assert!(
                total.length() < 1e-12 * scale,
                "{form:?}: net {total:?} against a scale {scale}"
            );
        }
    }

    #[test]
    fn smaller_eigenvalue_of_a_symmetric_matrix() {
        let m = Matrix::from_cols(Vector::new(2.0, 1.0), Vector::new(1.0, 2.0));
        assert!((smaller_eigenvalue(m) - 1.0).abs() < 1e-15);
        let m = Matrix::from_diagonal(Vector::new(0.5, 3.0));
        assert!((smaller_eigenvalue(m) - 0.5).abs() < 1e-15);
    }
}
