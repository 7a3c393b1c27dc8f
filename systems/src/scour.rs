//! Scour of the bed: the bed surface along x and the size of the hole.
//!
//! - bed surface: in bins of one particle spacing along x, the top (`y + d/2`) of the
//!   highest bed-bound grain; a bin that has lost all its bed-bound grains sits at the
//!   bottom of the sand region;
//! - scour depth `z_d`: the largest depth of the surface below the initial surface;
//! - scour length `L`: the length of the region around the deepest point that lies
//!   below the initial surface by more than half a grain (grain-scale roughness of a
//!   packed surface does not count);
//! - flank angles of the hole: on each side of the deepest point, within the hole, the
//!   least-squares slope of the surface over the bins whose depth lies between 20 %
//!   and 80 % of `z_d` (the rim and the rounded bottom left out);
//! - water surface: in bins along x, the top (`y + l0/2`) of the highest water
//!   particle (a splash above the surface counts; a figure takes the median over
//!   outputs).

use crate::components::Phase;
use crate::geometry::least_squares_line;
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};

/// Bins of the bed surface.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BedProfile {
    /// Left edge of the first bin (m).
    pub x_min: Real,
    /// Bin width (m).
    pub bin_width: Real,
    /// Bottom of the sand region (m): the surface of an emptied bin.
    pub floor: Real,
    /// Surface height of each bin (m).
    pub surface: Vec<Real>,
}

impl BedProfile {
    /// Bin centres (m).
    pub fn centres(&self) -> impl Iterator<Item = Real> + '_ {
        (0..self.surface.len()).map(|k| self.x_min + (k as Real + 0.5) * self.bin_width)
    }
}

/// The bed surface of the bed-bound grains of `diameter` (m) over `bins` bins of
/// `bin_width` (m) from `x_min` (m).
pub fn bed_surface(
    particles: &ParticleBuffers,
    diameter: Real,
    x_min: Real,
    bin_width: Real,
    bins: usize,
    floor: Real,
) -> BedProfile {
    let mut surface = vec![floor; bins];
    for i in 0..particles.len() {
        if particles.phase[i] != Phase::Solid || !particles.bed_bound[i] {
            continue;
        }
        let x = particles.position[i].x;
        let k = ((x - x_min) / bin_width).floor();
        if k >= 0.0 && (k as usize) < bins {
            let top = particles.position[i].y + 0.5 * diameter;
            surface[k as usize] = surface[k as usize].max(top);
        }
    }
    BedProfile {
        x_min,
        bin_width,
        floor,
        surface,
    }
}

/// The water surface over `bins` bins of `bin_width` (m) from `x_min` (m): the top of
/// the highest water particle of spacing `l0` (m) in each, `None` in a bin without
/// water.
pub fn water_surface(
    particles: &ParticleBuffers,
    l0: Real,
    x_min: Real,
    bin_width: Real,
    bins: usize,
) -> Vec<Option<Real>> {
    let mut surface: Vec<Option<Real>> = vec![None; bins];
    for i in 0..particles.len() {
        if particles.phase[i] != Phase::Fluid {
            continue;
        }
        let k = ((particles.position[i].x - x_min) / bin_width).floor();
        if k >= 0.0 && (k as usize) < bins {
            let top = particles.position[i].y + 0.5 * l0;
            let slot = &mut surface[k as usize];
            *slot = Some(slot.map_or(top, |y| y.max(top)));
        }
    }
    surface
}

/// Scour depth `z_d` and length `L` (m) of `current` against `initial`, with the
/// half-grain threshold `threshold` (m) for the length.
pub fn scour_size(initial: &BedProfile, current: &BedProfile, threshold: Real) -> (Real, Real) {
    hole(initial, current, threshold).map_or((0.0, 0.0), |h| {
        let length = h.region.map_or(0.0, |(first, last)| {
            (last - first + 1) as Real * current.bin_width
        });
        (h.depth(), length)
    })
}

/// The largest lowering (m, ≥ 0) of `current` below `initial` over the bins whose
/// centres lie in `[x_from, x_to)`: at the apron's downstream end, the depth that
/// undermines it (0 where no bin lies there).
pub fn lowering_between(
    initial: &BedProfile,
    current: &BedProfile,
    x_from: Real,
    x_to: Real,
) -> Real {
    current
        .centres()
        .zip(initial.surface.iter().zip(&current.surface))
        .filter(|(x, _)| (x_from..x_to).contains(x))
        .map(|(_, (a, b))| (a - b).max(0.0))
        .fold(0.0, Real::max)
}

/// The deficit of a bed surface below its initial one, around its deepest bin.
struct Hole {
    /// Depth of each bin below the initial surface (m, ≥ 0).
    deficit: Vec<Real>,
    /// The deepest bin (the first of equals).
    deepest: usize,
    /// First and last bins around it deeper than the threshold; `None` where the
    /// deepest is no deeper.
    region: Option<(usize, usize)>,
}

impl Hole {
    fn depth(&self) -> Real {
        self.deficit[self.deepest]
    }
}

/// The hole of `current` against `initial` for the threshold `threshold` (m); `None`
/// for a profile without bins.
fn hole(initial: &BedProfile, current: &BedProfile, threshold: Real) -> Option<Hole> {
    let deficit: Vec<Real> = initial
        .surface
        .iter()
        .zip(&current.surface)
        .map(|(a, b)| (a - b).max(0.0))
        .collect();
    let (deepest, &depth) = deficit
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    let region = (depth > threshold).then(|| {
        let below = |k: usize| deficit[k] > threshold;
        let mut first = deepest;
        while first > 0 && below(first - 1) {
            first -= 1;
        }
        let mut last = deepest;
        while last + 1 < deficit.len() && below(last + 1) {
            last += 1;
        }
        (first, last)
    });
    Some(Hole {
        deficit,
        deepest,
        region,
    })
}

/// Angles (degrees) of the upstream and downstream flanks of the hole of `current`
/// against `initial` (see the module doc); `None` for a flank with fewer than three
/// bins in its band, or without a hole.
pub fn hole_flank_angles(
    initial: &BedProfile,
    current: &BedProfile,
    threshold: Real,
) -> (Option<Real>, Option<Real>) {
    let Some(Hole {
        deficit,
        deepest,
        region: Some((first, last)),
    }) = hole(initial, current, threshold)
    else {
        return (None, None);
    };
    let depth = deficit[deepest];
    let centres: Vec<Real> = current.centres().collect();
    let angle = |bins: std::ops::RangeInclusive<usize>| {
        let points: Vec<Vector> = bins
            .filter(|&k| deficit[k] >= 0.2 * depth && deficit[k] <= 0.8 * depth)
            .map(|k| Vector::new(centres[k], current.surface[k]))
            .collect();
        (points.len() >= 3).then(|| least_squares_line(&points).1.abs().atan().to_degrees())
    };
    (angle(first..=deepest), angle(deepest..=last))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile(surface: Vec<Real>) -> BedProfile {
        BedProfile {
            x_min: 0.0,
            bin_width: 0.005,
            floor: -0.04,
            surface,
        }
    }

    #[test]
    fn scour_depth_and_length_of_a_hole() {
        let initial = profile(vec![0.0; 10]);
        let current = profile(vec![
            0.0, -0.001, -0.004, -0.012, -0.02, -0.015, -0.006, -0.002, 0.0, 0.0,
        ]);
        let (depth, length) = scour_size(&initial, &current, 0.0025);
        assert!((depth - 0.02).abs() < 1e-15);
        // Bins 2..=6 lie more than 2.5 mm below: 5 bins of 5 mm.
        assert!((length - 0.025).abs() < 1e-15);
        assert_eq!(scour_size(&initial, &initial, 0.0025), (0.0, 0.0));
        // At the apron's end, the first 3 bins (centres 2.5, 7.5, 12.5 mm): 4 mm; the
        // hole's bottom lies beyond them; a window of no bin gives 0.
        assert!((lowering_between(&initial, &current, 0.0, 0.015) - 0.004).abs() < 1e-15);
        assert!((lowering_between(&initial, &current, 0.0, 0.05) - 0.02).abs() < 1e-15);
        assert_eq!(lowering_between(&initial, &current, 1.0, 2.0), 0.0);
    }

    #[test]
    fn flank_angles_of_a_v_shaped_hole() {
        // Upstream flank at 30°, downstream at 15°, 5 cm deep, in bins of 5 mm.
        let bins = 80;
        let centre = |k: usize| (k as Real + 0.5) * 0.005;
        let bottom = centre(30);
        let surface = (0..bins)
            .map(|k| {
                let x = centre(k);
                let drop = if x < bottom {
                    (bottom - x) * 30f64.to_radians().tan()
                } else {
                    (x - bottom) * 15f64.to_radians().tan()
                };
                (drop - 0.05).min(0.0)
            })
            .collect();
        let (up, down) = hole_flank_angles(&profile(vec![0.0; bins]), &profile(surface), 0.0025);
        assert!((up.unwrap() - 30.0).abs() < 1e-9, "{up:?}");
        assert!((down.unwrap() - 15.0).abs() < 1e-9, "{down:?}");
        let flat = profile(vec![0.0; bins]);
        assert_eq!(hole_flank_angles(&flat, &flat, 0.0025), (None, None));
    }

    #[test]
    fn surface_is_the_top_of_the_highest_bed_bound_grain() {
        let mut p = ParticleBuffers::default();
        p.resize(3);
        p.phase = vec![Phase::Solid, Phase::Solid, Phase::Fluid];
        p.bed_bound = vec![true, false, false];
        p.position[0] = crate::real::Vector::new(0.0075, -0.0025);
        p.position[1] = crate::real::Vector::new(0.0075, 0.01); // released: ignored
        p.position[2] = crate::real::Vector::new(0.0075, 0.02);
        let bed = bed_surface(&p, 0.005, 0.0, 0.005, 3, -0.04);
        assert_eq!(bed.surface, vec![-0.04, 0.0, -0.04]);
    }

    #[test]
    fn water_surface_is_the_top_of_the_highest_water_particle() {
        let mut p = ParticleBuffers::default();
        p.resize(4);
        p.phase = vec![Phase::Fluid, Phase::Fluid, Phase::Solid, Phase::Wall];
        p.position[0] = crate::real::Vector::new(0.0075, 0.01);
        p.position[1] = crate::real::Vector::new(0.0080, 0.02);
        p.position[2] = crate::real::Vector::new(0.0125, 0.05); // a grain: not water
        p.position[3] = crate::real::Vector::new(0.0025, 0.05); // a wall: not water
        let surface = water_surface(&p, 0.005, 0.0, 0.005, 3);
        assert_eq!(surface, vec![None, Some(0.0225), None]);
    }
}
