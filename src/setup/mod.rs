//! From a scene to particles: validation, then the lattice of wall, dummy and fluid
//! particles. Everything that can be wrong with a scene is found here, before a single
//! step runs.

use std::collections::BTreeMap;

use scour_systems::components::Phase;
use scour_systems::geometry::{
    Lattice, bounding_box, depth_behind_polyline, polygon_area, polygon_contains,
    polygon_self_intersects, signed_distance_to_polyline,
};
use scour_systems::real::{Real, Vector};

use crate::error::SceneError;
use crate::scene::{Packing, Probe, SceneSource, vector};

mod validation;
use validation::check_particle_budget;
pub use validation::validate;

/// Column names written by the engine itself; probes may not reuse them.
pub const STANDARD_COLUMNS: [&str; 10] = [
    "time_s",
    "step",
    "dt_s",
    "n_fluid",
    "n_wall",
    "n_dummy_wall",
    "n_solid",
    "kinetic_energy_j",
    "potential_energy_j",
    "max_speed_m_s",
];

/// One particle before it becomes an entity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitialParticle {
    /// Phase.
    pub phase: Phase,
    /// Position (m).
    pub position: Vector,
    /// Velocity (m/s).
    pub velocity: Vector,
    /// Angular velocity (rad/s), grains only.
    pub angular_velocity: Real,
    /// Bed-bound flag, grains only.
    pub bed_bound: bool,
}

impl InitialParticle {
    fn at(phase: Phase, position: Vector, velocity: Vector) -> Self {
        Self {
            phase,
            position,
            velocity,
            angular_velocity: 0.0,
            bed_bound: false,
        }
    }
}

/// The particles of a scene before they become entities: fluid, walls, dummies,
/// grains, in that order (their ids follow it).
#[derive(Clone, Debug, Default)]
pub struct InitialParticles {
    /// The particles.
    pub particles: Vec<InitialParticle>,
}

impl InitialParticles {
    /// Number of particles of `phase`.
    pub fn count(&self, phase: Phase) -> usize {
        self.particles.iter().filter(|p| p.phase == phase).count()
    }
}

/// Courant number `c Δt / l0` of a scene.
pub fn courant_number(source: &SceneSource) -> Real {
    let n = &source.scene.numerics;
    n.sound_speed_m_s * n.time_step_s / n.particle_spacing_m
}

/// Viscous diffusion number `ν Δt / l0²` of a scene.
pub fn diffusion_number(source: &SceneSource) -> Real {
    let n = &source.scene.numerics;
    source.scene.materials.water.kinematic_viscosity_m2_s * n.time_step_s
        / (n.particle_spacing_m * n.particle_spacing_m)
}

/// A displacement in `[-1, 1]²` that depends only on the lattice index (SplitMix64
/// of the index): reproducible and independent of the region's other points.
fn jitter_of(row: i64, column: i64) -> Vector {
    let mix = scour_systems::random::splitmix64;
    let seed = (row as u64).wrapping_mul(0x1_0000_0001) ^ (column as u64);
    let a = mix(seed);
    let b = mix(a);
    let unit = |z: u64| (z >> 11) as Real / (1u64 << 53) as Real * 2.0 - 1.0;
    Vector::new(unit(a), unit(b))
}

/// Most candidates per grain a random packing may try: beyond a few hundred RSA adds
/// next to nothing, and the set-up's time grows with it.
pub const MAX_ATTEMPTS_PER_GRAIN: u32 = 1000;

/// An error about the `k`-th entry of the `effects` list, located on its line.
pub fn effect_invalid(source: &SceneSource, k: usize, message: String) -> SceneError {
    let effect = &source.scene.effects[k];
    let quoted = format!("\"{effect}\"");
    let line = source.text.find("effects").and_then(|list| {
        let at = source.text[list..].find(&quoted)? + list;
        Some(source.text[..at].matches('\n').count() + 1)
    });
    SceneError::Invalid {
        file: source.path.clone(),
        line,
        field: format!("effects.{k}"),
        message,
    }
}

/// Grains of the sand beds (hexagonal packing, bed-bound) and the single grains. A
/// grain that reaches behind a wall is an error.
fn generate_grains(
    source: &SceneSource,
    depth_at: &dyn Fn(Vector) -> Option<(Real, usize)>,
) -> Result<Vec<InitialParticle>, SceneError> {
    let scene = &source.scene;
    let Some(sand) = &scene.materials.sand else {
        return Ok(Vec::new());
    };
    let mut grains = Vec::new();
    let period = crate::periodic::period_of(scene);
    // A disc that merely overlaps a wall line starts in contact with it; a centre
    // behind the wall is a scene error.
    let check = |field: String, p: Vector| -> Result<(), SceneError> {
        if let Some((depth, w)) = depth_at(p) {
            return Err(source.invalid(
                &field,
                format!(
                    "a grain at {p:?} lies {depth:.4} m behind wall `{}`",
                    scene.all_walls()[w].name
                ),
            ));
        }
        Ok(())
    };
    for (k, bed) in scene.sand_beds.iter().enumerate() {
        let polygon: Vec<Vector> = bed.polygon.iter().map(|&p| vector(p)).collect();
        let centres = match (bed.packing, period) {
            (Packing::Hexagonal, Some(period)) => {
                crate::periodic::hexagonal_packing(&polygon, sand.diameter_m, period)
            }
            (Packing::Hexagonal, None) => {
                scour_systems::dem::hexagonal_packing(&polygon, sand.diameter_m)
            }
            (
                Packing::Random {
                    seed,
                    attempts_per_grain,
                },
                Some(period),
            ) => crate::periodic::random_packing(
                &polygon,
                sand.diameter_m,
                seed,
                attempts_per_grain,
                period,
            ),
            (
                Packing::Random {
                    seed,
                    attempts_per_grain,
                },
                None,
            ) => scour_systems::dem::random_packing(
                &polygon,
                sand.diameter_m,
                seed,
                attempts_per_grain,
            ),
        };
        for p in centres {
            check(format!("sand_beds.{k}.polygon"), p)?;
            grains.push(InitialParticle {
                bed_bound: true,
                ..InitialParticle::at(Phase::Solid, p, Vector::ZERO)
            });
        }
    }
    for (k, grain) in scene.grains.iter().enumerate() {
        let mut p = vector(grain.at);
        if let Some((min, length)) = period {
            p = scour_systems::neighbors::PeriodicX { min, length }.wrap(p);
        }
        check(format!("grains.{k}.at"), p)?;
        grains.push(InitialParticle {
            phase: Phase::Solid,
            position: p,
            velocity: vector(grain.velocity_m_s),
            angular_velocity: grain.angular_velocity_rad_s,
            bed_bound: grain.bed_bound,
        });
    }
    Ok(grains)
}

/// The scene's lattice.
pub fn lattice(source: &SceneSource) -> Lattice {
    Lattice {
        spacing: source.scene.numerics.particle_spacing_m,
        origin: vector(source.scene.domain.lattice_origin_m),
    }
}

/// Generates the initial particles: walls and dummies behind every wall polyline,
/// water in every fluid region. A fluid lattice point on the solid side of a wall is
/// an error (the region overlaps the wall).
pub fn generate_particles(source: &SceneSource) -> Result<InitialParticles, SceneError> {
    let scene = &source.scene;
    let lattice = lattice(source);
    let l0 = lattice.spacing;
    check_particle_budget(source)?;
    let wall_depth = scene.numerics.wall_layers as Real * l0;
    let total_depth = scene.numerics.wall_band_m();
    let walls: Vec<Vec<Vector>> = scene.wall_polylines();
    // Depth of a point behind the nearest wall, with that wall's index.
    let depth_at = |p: Vector| -> Option<(Real, usize)> {
        walls
            .iter()
            .enumerate()
            .filter_map(|(k, w)| depth_behind_polyline(w, p).map(|d| (d, k)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
    };

    // A periodic domain holds one period of everything (`crate::periodic`).
    let period = crate::periodic::period_of(scene);
    let in_period = |p: Vector| period.is_none_or(|period| crate::periodic::in_period(period, p.x));
    // Fluid, deduplicated across regions by lattice index (BTreeMap: deterministic
    // order); where regions overlap, the later one's velocity holds.
    let mut fluid: BTreeMap<(i64, i64), (Vector, Vector)> = BTreeMap::new();
    // The sand displaces the water: no fluid inside a sand bed.
    let beds: Vec<Vec<Vector>> = scene
        .sand_beds
        .iter()
        .map(|b| b.polygon.iter().map(|&p| vector(p)).collect())
        .collect();
    for (k, region) in scene.fluids.iter().enumerate() {
        let polygon: Vec<Vector> = region.polygon.iter().map(|&p| vector(p)).collect();
        let velocity = vector(region.velocity_m_s);
        let (lo, hi) = bounding_box(&polygon);
        for p in lattice.points_in_box(lo, hi) {
            if !polygon_contains(&polygon, p)
                || beds.iter().any(|b| polygon_contains(b, p))
                || !in_period(p)
            {
                continue;
            }
            if let Some((depth, w)) = depth_at(p)
                && depth < total_depth
            {
                return Err(source.invalid(
                    &format!("fluids.{k}.polygon"),
                    format!(
                        "fluid region `{}` overlaps wall `{}`: the point {p:?} lies {depth:.4} m inside it",
                        region.name, scene.all_walls()[w].name
                    ),
                ));
            }
            let row = ((p.y - lattice.origin.y) / l0).floor() as i64;
            let column = ((p.x - lattice.origin.x) / l0).floor() as i64;
            let p = p + jitter_of(row, column) * (region.position_jitter_factor * l0);
            fluid.insert((row, column), (p, velocity));
        }
    }
    // The still pool behind a tail gate: every open lattice point under its surface.
    if let Some((from, to, surface)) = crate::channel_ends::pool_extent(scene) {
        for p in lattice.points_in_box(
            Vector::new(from, scene.domain.min_m.1),
            Vector::new(to, surface),
        ) {
            // In front of every wall's closest feature (the band test of `depth_at`
            // sees a point upstream of the gate as behind its back face).
            let open = walls
                .iter()
                .all(|w| signed_distance_to_polyline(w, p) > 0.0);
            if open && !beds.iter().any(|b| polygon_contains(b, p)) {
                let row = ((p.y - lattice.origin.y) / l0).floor() as i64;
                let column = ((p.x - lattice.origin.x) / l0).floor() as i64;
                fluid.entry((row, column)).or_insert((p, Vector::ZERO));
            }
        }
    }
    let mut particles = InitialParticles::default();
    particles.particles.extend(
        fluid
            .into_values()
            .map(|(p, u)| InitialParticle::at(Phase::Fluid, p, u)),
    );

    // Walls and dummies: every lattice point of the (grown) domain behind a wall.
    let (lo, hi) = (vector(scene.domain.min_m), vector(scene.domain.max_m));
    let grow = Vector::splat(total_depth + l0);
    let mut dummies = Vec::new();
    for p in lattice
        .points_in_box(lo - grow, hi + grow)
        .filter(|p| in_period(*p))
    {
        match depth_at(p) {
            Some((depth, _)) if depth < wall_depth => particles
                .particles
                .push(InitialParticle::at(Phase::Wall, p, Vector::ZERO)),
            Some((depth, _)) if depth < total_depth => dummies.push(p),
            _ => {}
        }
    }
    particles.particles.extend(
        dummies
            .into_iter()
            .map(|p| InitialParticle::at(Phase::DummyWall, p, Vector::ZERO)),
    );
    // A grain's centre is behind a wall when the wall's closest feature has it on its
    // solid side. (The band test above, right for laying wall particles, claims a
    // sliver of the open side below the start of a falling slope: the corner of the
    // pit under the downstream slope.)
    let behind_at = |p: Vector| -> Option<(Real, usize)> {
        walls
            .iter()
            .enumerate()
            .map(|(k, w)| (-signed_distance_to_polyline(w, p), k))
            .filter(|&(depth, _)| depth > 0.0)
            .max_by(|a, b| a.0.total_cmp(&b.0))
    };
    particles
        .particles
        .extend(generate_grains(source, &behind_at)?);
    if particles.particles.is_empty() {
        return Err(source.invalid(
            "fluids",
            "the scene has no particles: add a fluid region or a wall",
        ));
    }
    Ok(particles)
}
