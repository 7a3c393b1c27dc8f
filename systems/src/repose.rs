//! The angle of repose of a pile of grains, from its surface.
//!
//! The surface is the highest grain centre in each column of one diameter's width.
//! Between the lowest grain centre (the pile's base) and the highest (its top), the
//! height `H`: the flanks are the surface points on either side of the top that lie
//! between `0.2 H` and `0.8 H` above the base, each fitted by a least-squares line
//! `y = a + b x`; a flank's angle is `atan |b|` (degrees). The 20–80 % band leaves out
//! the rounded top and the toe, where grains that rolled away lie one layer deep.

use crate::geometry::least_squares_line;
use crate::real::{Real, Vector};

/// Least points a flank needs for its fit.
pub const MIN_FLANK_POINTS: usize = 3;

/// One flank of a pile: the least-squares line `y = a + b x` through its surface
/// points in the band.
#[derive(Clone, Debug, PartialEq)]
pub struct Flank {
    /// Intercept `a` (m).
    pub intercept: Real,
    /// Slope `b` (dimensionless).
    pub slope: Real,
    /// The surface points fitted (m).
    pub points: Vec<Vector>,
}

impl Flank {
    /// Its angle `atan |b|` (degrees).
    pub fn angle_deg(&self) -> Real {
        self.slope.abs().atan().to_degrees()
    }
}

/// The angles (degrees) of the left and right flanks of the pile of grain centres
/// `grains` (m) of `diameter` (m); `None` for a flank with fewer than
/// [`MIN_FLANK_POINTS`] surface points in the band, or a pile lower than two
/// diameters.
pub fn flank_angles(grains: &[Vector], diameter: Real) -> (Option<Real>, Option<Real>) {
    let (left, right) = flanks(grains, diameter);
    (left.map(|f| f.angle_deg()), right.map(|f| f.angle_deg()))
}

/// The left and right flanks of the pile of grain centres `grains` (m) of `diameter`
/// (m), as [`flank_angles`] fits them.
pub fn flanks(grains: &[Vector], diameter: Real) -> (Option<Flank>, Option<Flank>) {
    let finite: Vec<Vector> = grains.iter().copied().filter(|p| p.is_finite()).collect();
    let Some(base) = finite.iter().map(|p| p.y).reduce(Real::min) else {
        return (None, None);
    };
    let top = finite.iter().map(|p| p.y).fold(base, Real::max);
    let height = top - base;
    if height < 2.0 * diameter {
        return (None, None);
    }
    let left_edge = finite.iter().map(|p| p.x).fold(Real::INFINITY, Real::min);
    // The highest grain of each column, in column order.
    let mut columns: Vec<Option<Vector>> = Vec::new();
    for &p in &finite {
        let k = ((p.x - left_edge) / diameter) as usize;
        if columns.len() <= k {
            columns.resize(k + 1, None);
        }
        let highest = columns[k].get_or_insert(p);
        if p.y > highest.y || (p.y == highest.y && p.x < highest.x) {
            *highest = p;
        }
    }
    let surface: Vec<Vector> = columns.into_iter().flatten().collect();
    let peak = surface.iter().enumerate().fold(
        0,
        |best, (k, p)| if p.y > surface[best].y { k } else { best },
    );
    let in_band = |p: &&Vector| p.y >= base + 0.2 * height && p.y <= base + 0.8 * height;
    let fit = |points: Vec<Vector>| {
        (points.len() >= MIN_FLANK_POINTS).then(|| {
            let (intercept, slope) = least_squares_line(&points);
            Flank {
                intercept,
                slope,
                points,
            }
        })
    };
    (
        fit(surface[..peak].iter().filter(in_band).copied().collect()),
        fit(surface[peak + 1..]
            .iter()
            .filter(in_band)
            .copied()
            .collect()),
    )
}

/// The angle of repose (degrees): the mean of the two flanks' angles, or the one that
/// can be fitted; NaN when neither can.
pub fn repose_angle(grains: &[Vector], diameter: Real) -> Real {
    match flank_angles(grains, diameter) {
        (Some(left), Some(right)) => 0.5 * (left + right),
        (Some(one), None) | (None, Some(one)) => one,
        (None, None) => Real::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A triangular pile of hexagonally stacked discs: its flanks are at 60°, and a
    /// pile sheared to other slopes gives those slopes.
    #[test]
    fn the_flanks_of_a_stacked_triangle_and_of_sheared_piles() {
        let d = 0.005;
        for target in [60.0_f64, 33.0, 20.0] {
            let run = d * 3f64.sqrt() / 2.0 / target.to_radians().tan(); // x per row
            let mut grains = Vec::new();
            let rows = 30;
            for row in 0..rows {
                let y = row as Real * d * 3f64.sqrt() / 2.0;
                let half = (rows - row) as Real * run;
                let mut x = -half;
                while x <= half + 1e-12 {
                    grains.push(Vector::new(x, y));
                    x += d;
                }
            }
            // A grain that rolled away lies at the toe and must not count.
            grains.push(Vector::new(0.5, 0.0));
            let (left, right) = flank_angles(&grains, d);
            let (left, right) = (left.unwrap(), right.unwrap());
            assert!((left - target).abs() < 1.5, "{target}: left {left}");
            assert!((right - target).abs() < 1.5, "{target}: right {right}");
            assert!((repose_angle(&grains, d) - target).abs() < 1.5);
        }
    }

    #[test]
    fn a_flat_layer_has_no_flanks() {
        let grains: Vec<Vector> = (0..50)
            .map(|k| Vector::new(k as Real * 0.005, 0.0))
            .collect();
        assert_eq!(flank_angles(&grains, 0.005), (None, None));
        assert!(repose_angle(&grains, 0.005).is_nan());
        assert!(repose_angle(&[], 0.005).is_nan());
    }
}
