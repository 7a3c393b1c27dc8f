//! The checks against direct computations of what they measure.

use super::placement::*;
use super::*;
use crate::clock::StepClock;
use crate::components::Phase;
use crate::emps::number_density::number_density;
use crate::geometry::signed_distance_to_polyline;
use crate::kernels::NumberDensityWeight;
use crate::neighbors::CellGrid;
use crate::particles::{FluidRole, ParticleBuffers};
use crate::real::{Real, Vector};

#[test]
fn clustering_from_the_density_pass_matches_the_dedicated_scan() {
    let (l0, radius) = (0.01, 0.012);
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as Real / (1u64 << 53) as Real
    };
    let cloud: Vec<Vector> = (0..2500)
        .map(|_| Vector::new(next(), next()) * 0.5)
        .collect();
    let weight = NumberDensityWeight { re: 2.1 * l0 };
    let mut grid = CellGrid::new(Vector::ZERO, Vector::splat(0.5), weight.re, 0.3 * l0);
    let order = grid.build(&cloud).to_vec();
    let position: Vec<Vector> = order.iter().map(|&k| cloud[k as usize]).collect();
    let roles = [
        FluidRole::Fluid,
        FluidRole::Fluid,
        FluidRole::Wall,
        FluidRole::Dummy,
        FluidRole::Ignored,
    ];
    let role: Vec<FluidRole> = (0..position.len()).map(|i| roles[i % 5]).collect();
    let presence: Vec<Real> = (0..position.len())
        .map(|i| if i % 7 == 0 { 0.5 } else { 1.0 })
        .collect();
    let mut n = vec![0.0; position.len()];
    let nearest = number_density(
        &grid,
        &position,
        &role,
        &vec![Phase::Fluid; position.len()],
        1.0,
        &presence,
        weight,
        None,
        &mut n,
    );
    let scanned = closest_fluid_pair(&grid, &position, &role, &presence, radius);
    let measured = closest_measured_pair(nearest.expect("fluid in the cloud"), radius);
    assert!(scanned.is_some());
    assert_eq!(measured, scanned);
}

/// A weir-like polyline: floor, step down, slope, floor.
fn weir_like_wall() -> Vec<Vector> {
    vec![
        Vector::new(0.0, 0.1),
        Vector::new(0.3, 0.1),
        Vector::new(0.3, 0.0),
        Vector::new(0.5, 0.04),
        Vector::new(1.0, 0.04),
    ]
}

/// 48 000 points over and around [`weir_like_wall`].
fn points_around_the_weir() -> impl Iterator<Item = Vector> {
    (0..400).flat_map(|i| {
        (0..120).map(move |j| Vector::new(-0.1 + i as Real * 0.003, -0.1 + j as Real * 0.0035))
    })
}

#[test]
fn wall_band_holds_every_point_within_the_band_of_a_wall() {
    let wall = weir_like_wall();
    let band = 0.02;
    let mask = WallBand::new(std::slice::from_ref(&wall), band, 0.0);
    let (mut inside, mut skipped) = (0, 0);
    for p in points_around_the_weir() {
        let d = signed_distance_to_polyline(&wall, p).abs();
        if d <= band {
            inside += 1;
            assert!(mask.may_contain(p), "{p:?} at {d} m from the wall");
        } else if !mask.may_contain(p) {
            skipped += 1;
        }
    }
    assert!(inside > 1000, "the sample crosses the band");
    // The mask must also spare most of the open water, or it saves nothing.
    assert!(skipped > 20_000, "only {skipped} points skipped");
    // Nothing far from every wall, or not finite, can be behind one.
    assert!(!mask.may_contain(Vector::new(Real::NAN, 0.0)));
    assert!(!mask.may_contain(Vector::new(5.0, 5.0)));
}

/// With the band's segments, every particle's depth behind the walls is the one
/// from every segment of every line, to the bit; and the segments are few.
#[test]
fn wall_band_segments_give_the_depths_of_every_segment() {
    // With a kink of two short segments.
    let mut floor = weir_like_wall();
    floor.splice(4..4, [Vector::new(0.7, 0.04), Vector::new(0.71, 0.041)]);
    // A second line: a block standing on the floor.
    let block = vec![
        Vector::new(0.8, 0.04),
        Vector::new(0.8, 0.08),
        Vector::new(0.85, 0.08),
        Vector::new(0.85, 0.04),
    ];
    let walls = vec![floor, block];
    let band = 0.02;
    let mask = WallBand::new(&walls, band, 0.0);
    let (mut behind, mut segments, mut near) = (0, 0, 0);
    for point in points_around_the_weir() {
        let (p, phase) = ([point], [Phase::Fluid]);
        let indexed = deepest_wall_penetration(&p, &phase, &walls, band, Some(&mask));
        let full = deepest_wall_penetration(&p, &phase, &walls, band, None);
        assert_eq!(indexed, full, "{point:?}");
        behind += usize::from(full.is_some());
        let s = mask.segments_near(point);
        if !s.is_empty() {
            segments += s.len();
            near += 1;
        }
    }
    assert!(behind > 1000, "points behind a wall: {behind}");
    assert!(
        segments < 3 * near,
        "{segments} segments for {near} points near a wall, of 9"
    );
}

/// After any moves of at most the band's travel since the grid's build, every
/// particle behind a wall within the band is a candidate, so the deepest among
/// them is the deepest of all, to the bit; a particle that moved farther sends the
/// check back to every particle, and a new build chooses anew.
#[test]
fn band_candidates_hold_every_particle_that_can_be_behind_a_wall() {
    let walls = vec![weir_like_wall()];
    let (band, travel) = (0.02, 0.004);
    let near_walls = WallBand::new(&walls, band, travel);
    let cloud: Vec<Vector> = points_around_the_weir().collect();
    let (lo, hi) = crate::geometry::bounding_box(&cloud);
    let mut grid = CellGrid::new(lo, hi, 0.01, 0.003);
    let order = grid.build(&cloud).to_vec();
    let built: Vec<Vector> = order.iter().map(|&k| cloud[k as usize]).collect();
    let phase = vec![Phase::Fluid; built.len()];
    let mut candidates = BandCandidates::default();
    // Every particle moved by the full travel, in a direction of its own.
    let moved: Vec<Vector> = built
        .iter()
        .enumerate()
        .map(|(i, &x)| {
            let angle = i as Real * 2.399_963;
            x + Vector::new(angle.cos(), angle.sin()) * travel * 0.999
        })
        .collect();
    let slots = candidates
        .at(&grid, &moved, &near_walls)
        .expect("no particle moved farther than the travel")
        .to_vec();
    assert!(
        slots.len() < built.len() / 4,
        "{} candidates of {}",
        slots.len(),
        built.len()
    );
    let mut behind = 0;
    for (i, &x) in moved.iter().enumerate() {
        if deepest_wall_penetration(&[x], &[Phase::Fluid], &walls, band, None).is_some() {
            behind += 1;
            assert!(
                slots.binary_search(&(i as u32)).is_ok(),
                "{x:?} is no candidate"
            );
        }
    }
    assert!(behind > 1000, "particles behind the wall: {behind}");
    let full = deepest_wall_penetration(&moved, &phase, &walls, band, Some(&near_walls));
    let among = deepest_wall_penetration_among(&slots, &moved, &phase, &walls, &near_walls);
    assert!(full.is_some());
    assert_eq!(among, full);
    // One particle too far: no candidates.
    let mut strayed = moved.clone();
    strayed[17] += Vector::new(0.0, 2.0 * travel);
    assert!(candidates.at(&grid, &strayed, &near_walls).is_none());
    // A new build: the candidates follow its order.
    let order = grid.build(&moved).to_vec();
    let rebuilt: Vec<Vector> = order.iter().map(|&k| moved[k as usize]).collect();
    let slots = candidates.at(&grid, &rebuilt, &near_walls).unwrap();
    assert!(
        slots
            .iter()
            .all(|&i| near_walls.may_reach(rebuilt[i as usize]))
    );
    // Where most particles are candidates, the check measures every one instead.
    let everywhere = WallBand::new(&walls, band, 1.0);
    assert!(
        BandCandidates::default()
            .at(&grid, &rebuilt, &everywhere)
            .is_none()
    );
}

/// The fastest particle breaks a bound only past it: at the bound itself the run
/// goes on, a relative 1e-12 past it stops at that particle, whichever bound is
/// the smaller; walls never count.
#[test]
fn the_speed_bounds_stop_the_fastest_particle_just_past_either_bound() {
    use bevy_ecs::system::RunSystemOnce;
    let check = |max_speed: Real, speeds: &[(Phase, Real)]| {
        let mut world = World::new();
        let mut p = ParticleBuffers::default();
        p.resize(speeds.len());
        for (i, &(phase, speed)) in speeds.iter().enumerate() {
            p.phase[i] = phase;
            p.id[i] = i as u32;
            p.velocity[i] = Vector::new(0.6, -0.8) * speed;
        }
        world.insert_resource(p);
        world.insert_resource(StepClock {
            step: 0,
            time_s: 0.0,
            dt_s: 1e-4,
        });
        // Courant 0.2 at l0 = 1 mm, dt = 0.1 ms: 2 m/s.
        world.insert_resource(StabilityLimits {
            max_particle_courant: 0.2,
            max_speed,
            spacing: 1e-3,
            max_wall_penetration: 0.0,
            wall_thickness: 0.0,
            min_pair_distance: 0.0,
        });
        world.insert_resource(Instability::default());
        world.run_system_once(check_speed_bounds).unwrap();
        let found = world.resource::<Instability>().0.clone();
        found.map(|d| (d.criterion, d.particle_id))
    };
    let courant_speed = 0.2 * 1e-3 / 1e-4;
    let just_past = |bound: Real| bound * (1.0 + 1e-12);
    for (max_speed, bound, criterion) in [
        (10.0, courant_speed, "courant_bound"),
        (1.5, 1.5, "runaway_speed"),
    ] {
        let mut speeds = vec![(Phase::Fluid, 0.1 * bound); 3000];
        speeds[1200] = (Phase::Solid, 0.999 * bound);
        speeds[2100] = (Phase::Wall, 100.0);
        speeds[2900] = (Phase::Fluid, bound);
        assert_eq!(check(max_speed, &speeds), None, "{criterion} at the bound");
        speeds[2900].1 = just_past(bound);
        assert_eq!(
            check(max_speed, &speeds),
            Some((criterion.to_string(), 2900)),
            "{criterion} just past the bound"
        );
    }
}
