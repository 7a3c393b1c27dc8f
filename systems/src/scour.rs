//! Scour of the bed: the bed surface along x and the size of the hole.
//!
//! - bed surface: in bins of one particle spacing along x, the top (`y + d/2`) of the
//!   highest bed-bound grain; a bin that has lost all its bed-bound grains sits at the
//!   bottom of the sand region;
//! - scour depth `z_d`: the largest depth of the surface below the initial surface;
//! - scour length `L`: the length of the region around the deepest point that lies
//!   below the initial surface by more than half a grain (grain-scale roughness of a
//!   packed surface does not count).

use crate::components::Phase;
use crate::particles::ParticleBuffers;
use crate::real::Real;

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

/// Scour depth `z_d` and length `L` (m) of `current` against `initial`, with the
/// half-grain threshold `threshold` (m) for the length.
pub fn scour_size(initial: &BedProfile, current: &BedProfile, threshold: Real) -> (Real, Real) {
    let deficit: Vec<Real> = initial
        .surface
        .iter()
        .zip(&current.surface)
        .map(|(a, b)| (a - b).max(0.0))
        .collect();
    let Some((deepest, &depth)) = deficit.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))
    else {
        return (0.0, 0.0);
    };
    if depth <= threshold {
        return (depth, 0.0);
    }
    let below = |k: usize| deficit[k] > threshold;
    let mut first = deepest;
    while first > 0 && below(first - 1) {
        first -= 1;
    }
    let mut last = deepest;
    while last + 1 < deficit.len() && below(last + 1) {
        last += 1;
    }
    (depth, (last - first + 1) as Real * current.bin_width)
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
}
