//! Discrete Element Method for the sand, eqs. 3–4 and 13–15 of the paper.
//!
//! | module | model | equations |
//! |---|---|---|
//! | [`linear_spring_dashpot`] | contact law with Coulomb slider and history | 13–15 |
//! | [`ai2011_rolling_resistance`] | rolling resistance, model C of Ai et al. (2011) (effect `rolling_resistance`) | – |
//! | [`packing`] | initial beds: hexagonal lattice, loose random heap | – |
//! | this module | sphere properties, contact search, integration of eqs. 3–4 | 3, 4 |
//!
//! Grains are spheres for mass, inertia and projected area (`m = ρ π d³/6`,
//! `I = m d²/10`, `A = π d²/4`, physics.md) moving in the vertical plane. They touch
//! each other and the wall polylines (exact flat walls, not wall particles, so that
//! sliding and rolling follow the analytic results). Contacts are found with the one
//! neighbour primitive and evaluated in gather form: each grain computes the force of
//! each of its contacts on itself and keeps its own copy of the tangential history,
//! keyed by the partner's particle id so that it survives re-sorts; the two copies of
//! a pair stay equal and opposite because the arithmetic is antisymmetric.
//!
//! Translation (eq. 3) and rotation (eq. 4) are integrated by symplectic Euler, with
//! `n_sub` sub-steps per fluid step so that a contact lasts at least
//! `steps_per_contact` DEM steps.

pub mod ai2011_rolling_resistance;
pub mod linear_spring_dashpot;
pub mod packing;

use bevy_ecs::prelude::*;
use rayon::prelude::*;

use crate::clock::StepClock;
use crate::components::Phase;
use crate::geometry::{SegmentCells, cross};
use crate::gravity::Gravity;
use crate::neighbors::{NeighborGrid, refresh_neighbor_grid};
use crate::parallel::{MIN_PARTICLES_PER_TASK, SCAN_CHUNK, deterministic_sum};
use crate::particles::ParticleBuffers;
use crate::real::{Real, Vector};
use ai2011_rolling_resistance::{RollingConstants, RollingResistance, rolling_moment};
use linear_spring_dashpot::{ContactConstants, contact_force};

pub use crate::components::AngularVelocity;
pub use packing::{disc_inside, hexagonal_packing, random_packing, uniform_sequence};

/// Most contacts a grain keeps at once: six equal neighbours in a packed plane, plus
/// walls, with room to spare.
pub const MAX_CONTACTS: usize = 12;

/// Partner id of an empty history entry.
pub const NO_PARTNER: u32 = u32::MAX;

/// Slot of a grain that has left the simulation (removed at the outflow).
pub const NO_SLOT: u32 = u32::MAX;

/// Partner ids from here up are wall features: `WALL_PARTNER + 2 k` is the face of
/// segment `k`, `WALL_PARTNER + 2 k + 1` its first vertex.
pub const WALL_PARTNER: u32 = 0xF000_0000;

/// Material and contact constants of the sand, resolved from the scene.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SandProperties {
    /// Diameter `d` (m).
    pub diameter: Real,
    /// Density (kg/m³) of the grain as the model sees it.
    pub density: Real,
    /// Mass `ρ π d³ / 6` (kg).
    pub mass: Real,
    /// Moment of inertia `m d² / 10` (kg m²).
    pub inertia: Real,
    /// Constants of grain–grain contacts.
    pub grain: ContactConstants,
    /// Constants of grain–wall contacts.
    pub wall: ContactConstants,
}

impl SandProperties {
    /// Mass (kg) and moment of inertia (kg m²) of a sphere of `diameter` and `density`.
    pub fn sphere(diameter: Real, density: Real) -> (Real, Real) {
        let mass = density * std::f64::consts::PI * diameter.powi(3) / 6.0;
        (mass, mass * diameter * diameter / 10.0)
    }

    /// Projected area `π d² / 4` (m²).
    pub fn projected_area(&self) -> Real {
        std::f64::consts::PI * self.diameter * self.diameter / 4.0
    }
}

/// A wall segment for grain contacts: the solid lies on its right-hand side.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WallSegment {
    /// Start (m).
    pub a: Vector,
    /// End (m).
    pub b: Vector,
    /// Whether the start vertex is a contact feature of its own (first segment of a
    /// polyline or a convex corner); otherwise it belongs to the previous segment.
    pub start_vertex: bool,
}

/// Wall segments of polylines (solid on the right). A start vertex is a contact
/// feature where the polyline begins and at corners that are convex seen from the
/// open side (a right turn); at concave corners the two faces meet the grain.
pub fn wall_segments(polylines: &[Vec<Vector>]) -> Vec<WallSegment> {
    let mut segments = Vec::new();
    for line in polylines {
        for k in 0..line.len().saturating_sub(1) {
            let (a, b) = (line[k], line[k + 1]);
            if (b - a).length_squared() == 0.0 {
                continue;
            }
            let start_vertex = k == 0 || cross(line[k] - line[k - 1], b - a) < 0.0;
            segments.push(WallSegment { a, b, start_vertex });
        }
    }
    segments
}

/// The wall segments of the grain contacts, with the cells that find those near a
/// grain: a grain of weir Case 2 tested each of the flume's eight segments twice per
/// step (its contacts and the bed release), where one or two lie near it.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GrainWalls {
    segments: Vec<WallSegment>,
    cells: SegmentCells,
}

impl GrainWalls {
    /// The walls `segments` of grains of `diameter` (m).
    pub fn new(segments: Vec<WallSegment>, diameter: Real) -> Self {
        let ends: Vec<(Vector, Vector)> = segments.iter().map(|s| (s.a, s.b)).collect();
        // Cells of four diameters: one or two segments each along a flume, in a few
        // kilobytes (of one diameter, a 1.3 m flume took 52 KB, 28 bytes per
        // particle of weir Case 1).
        let cells = SegmentCells::new(&ends, diameter, 4.0 * diameter, |_| true);
        Self { segments, cells }
    }

    /// Every segment.
    pub fn segments(&self) -> &[WallSegment] {
        &self.segments
    }

    /// The segments (index, segment) that may lie within a diameter of a grain centred
    /// at `p` (m), ascending: each that does, so that every contact test of a grain
    /// against the walls (which reach at most `TOUCH_TOLERANCE d / 2`) finds what it
    /// would find among every segment, in the same order.
    #[inline]
    pub fn near(&self, p: Vector) -> impl Iterator<Item = (usize, &WallSegment)> {
        self.cells
            .near(p)
            .iter()
            .map(|&k| (k as usize, &self.segments[k as usize]))
    }
}

/// Damping ratio `η / (2 √(m* k))` of a contact of effective mass `m*` (kg).
pub fn damping_ratio_of(stiffness: Real, damping: Real, effective_mass: Real) -> Real {
    damping / (2.0 * (effective_mass * stiffness).sqrt())
}

/// History of one grain's contacts: the tangential displacement and the rolling
/// spring torque of each.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContactHistory {
    /// Partner ids ([`NO_PARTNER`] where empty).
    pub partner: [u32; MAX_CONTACTS],
    /// Tangential displacement `δ_s` of each contact (m), from this grain's side.
    pub displacement: [Vector; MAX_CONTACTS],
    /// Rolling spring torque `M_k` of each contact (N m), from this grain's side
    /// ([`ai2011_rolling_resistance`]; zero without rolling resistance).
    pub rolling: [Real; MAX_CONTACTS],
}

impl Default for ContactHistory {
    fn default() -> Self {
        Self {
            partner: [NO_PARTNER; MAX_CONTACTS],
            displacement: [Vector::ZERO; MAX_CONTACTS],
            rolling: [0.0; MAX_CONTACTS],
        }
    }
}

impl ContactHistory {
    /// The stored tangential displacement (m) and rolling spring torque (N m) of the
    /// contact with `partner`, zero for a new contact.
    #[inline]
    pub fn kept_with(&self, partner: u32) -> (Vector, Real) {
        self.partner
            .iter()
            .position(|&p| p == partner)
            .map_or((Vector::ZERO, 0.0), |k| {
                (self.displacement[k], self.rolling[k])
            })
    }

    /// Number of active contacts.
    pub fn len(&self) -> usize {
        self.partner.iter().filter(|&&p| p != NO_PARTNER).count()
    }

    /// Whether no contact is active.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Everything the DEM keeps between steps, indexed by grain (dense, in particle-id
/// order), never by buffer slot.
#[derive(Resource, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct DemState {
    /// Sand properties.
    pub properties: SandProperties,
    /// DEM sub-steps per fluid step.
    pub substeps: u32,
    /// Wall segments.
    pub walls: GrainWalls,
    /// Grain index of each particle id ([`NO_PARTNER`] for other particles).
    pub grain_of_id: Vec<u32>,
    /// Buffer slot of each grain, refreshed after every re-sort.
    pub slot_of_grain: Vec<u32>,
    /// Contact history of each grain (current and scratch for the next sub-step).
    pub history: Vec<ContactHistory>,
    next_history: Vec<ContactHistory>,
    /// Contact force on each grain (N).
    pub force: Vec<Vector>,
    /// Contact torque on each grain (N m).
    pub torque: Vec<Real>,
    /// External force on each grain held over the sub-steps (N): fluid forces.
    pub external_force: Vec<Vector>,
    /// Largest overlap of each grain's contacts (m).
    pub max_overlap: Vec<Real>,
    grid_builds_seen: u64,
}

impl DemState {
    /// State for the grains among `ids`/`phases` (all particles, any order).
    pub fn new(
        properties: SandProperties,
        substeps: u32,
        walls: Vec<WallSegment>,
        ids: &[u32],
        phases: &[Phase],
    ) -> Self {
        let mut grain_ids: Vec<u32> = ids
            .iter()
            .zip(phases)
            .filter(|(_, p)| **p == Phase::Solid)
            .map(|(i, _)| *i)
            .collect();
        grain_ids.sort_unstable();
        let max_id = ids.iter().copied().max().map_or(0, |m| m as usize + 1);
        let mut grain_of_id = vec![NO_PARTNER; max_id];
        for (k, &id) in grain_ids.iter().enumerate() {
            grain_of_id[id as usize] = k as u32;
        }
        let n = grain_ids.len();
        Self {
            properties,
            substeps,
            walls: GrainWalls::new(walls, properties.diameter),
            grain_of_id,
            slot_of_grain: vec![0; n],
            history: vec![ContactHistory::default(); n],
            next_history: vec![ContactHistory::default(); n],
            force: vec![Vector::ZERO; n],
            torque: vec![0.0; n],
            external_force: vec![Vector::ZERO; n],
            max_overlap: vec![0.0; n],
            grid_builds_seen: u64::MAX,
        }
    }

    /// Number of grains.
    pub fn grains(&self) -> usize {
        self.history.len()
    }

    /// Brings the grain slots up to date after any re-sort of the buffers since the last
    /// call (every user of [`Self::slot_of_grain`] calls this first: any stage may
    /// rebuild the grid).
    pub fn follow_grid(&mut self, particles: &ParticleBuffers, neighbors: &NeighborGrid) {
        if self.grid_builds_seen != neighbors.builds {
            self.locate_grains(particles);
            self.grid_builds_seen = neighbors.builds;
        }
    }

    /// Re-reads the slot of every grain from the buffers; grains no longer there get
    /// [`NO_SLOT`] and take no further part.
    pub fn locate_grains(&mut self, particles: &ParticleBuffers) {
        self.slot_of_grain.fill(NO_SLOT);
        for (slot, (&id, &phase)) in particles.id.iter().zip(&particles.phase).enumerate() {
            if phase == Phase::Solid {
                let grain = self.grain_of_id[id as usize];
                self.slot_of_grain[grain as usize] = slot as u32;
            }
        }
    }

    /// The centres (m) of the grains present, in grain order.
    pub fn grain_positions(&self, particles: &ParticleBuffers) -> Vec<Vector> {
        self.slot_of_grain
            .iter()
            .filter(|&&slot| slot != NO_SLOT)
            .map(|&slot| particles.position[slot as usize])
            .collect()
    }

    /// Number of active contacts, each pair counted once.
    pub fn contact_count(&self) -> usize {
        let mut grain_pairs = 0;
        let mut wall_contacts = 0;
        for h in &self.history {
            for &p in &h.partner {
                if p == NO_PARTNER {
                    continue;
                }
                if p >= WALL_PARTNER {
                    wall_contacts += 1
                } else {
                    grain_pairs += 1
                }
            }
        }
        grain_pairs / 2 + wall_contacts
    }
}

/// The contact of a grain (centre `p`, radius `r`) with a wall segment, if any:
/// `(unit normal from the grain towards the wall, overlap, partner id)`.
#[inline]
pub fn wall_contact(p: Vector, r: Real, k: usize, s: &WallSegment) -> Option<(Vector, Real, u32)> {
    // A contact puts the centre within `r` of the segment, so inside its bounding box
    // grown by `r`: most segments of a wall are culled here, before the root and
    // divisions below (grown a little more, so that rounding never culls a contact
    // that the exact test finds).
    let reach = r * (1.0 + 1e-9);
    if p.x + reach < s.a.x.min(s.b.x)
        || p.x - reach > s.a.x.max(s.b.x)
        || p.y + reach < s.a.y.min(s.b.y)
        || p.y - reach > s.a.y.max(s.b.y)
    {
        return None;
    }
    segment_contact(p, r, k, s)
}

/// [`wall_contact`] without the bounding-box cull: the exact test.
fn segment_contact(p: Vector, r: Real, k: usize, s: &WallSegment) -> Option<(Vector, Real, u32)> {
    let ab = s.b - s.a;
    let length = ab.length();
    let t = (p - s.a).dot(ab) / (length * length);
    // Signed distance, positive on the open (left) side.
    let open_side = cross(ab, p - s.a) / length;
    if (0.0..=1.0).contains(&t) {
        if open_side < r && open_side > -r {
            let inward = Vector::new(ab.y, -ab.x) / length; // towards the solid
            return Some((inward, r - open_side, WALL_PARTNER + 2 * k as u32));
        }
        return None;
    }
    if t < 0.0 && s.start_vertex && open_side > -r * 1e-9 {
        let to_vertex = s.a - p;
        let d = to_vertex.length();
        if d < r && d > 0.0 {
            return Some((to_vertex / d, r - d, WALL_PARTNER + 2 * k as u32 + 1));
        }
    }
    None
}

/// Contact forces and torques on every grain, eqs. 13–15, in gather form, with the
/// rolling resistance of `rolling` where given. Reads the history of the last sub-step
/// and writes the new one.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn contact_forces(
    grid: &crate::neighbors::CellGrid,
    particles: &ParticleBuffers,
    properties: &SandProperties,
    walls: &GrainWalls,
    slot_of_grain: &[u32],
    history: &[ContactHistory],
    rolling: Option<&RollingResistance>,
    dt: Real,
    next_history: &mut [ContactHistory],
    force: &mut [Vector],
    torque: &mut [Real],
    max_overlap: &mut [Real],
) {
    let radius = 0.5 * properties.diameter;
    next_history
        .par_iter_mut()
        .zip(force.par_iter_mut())
        .zip(torque.par_iter_mut())
        .zip(max_overlap.par_iter_mut())
        .with_min_len(MIN_PARTICLES_PER_TASK)
        .enumerate()
        .for_each(|(grain, (((next, f), tau), overlap_max))| {
            *f = Vector::ZERO;
            *tau = 0.0;
            *overlap_max = 0.0;
            if slot_of_grain[grain] == NO_SLOT {
                *next = ContactHistory::default();
                return;
            }
            let i = slot_of_grain[grain] as usize;
            let (xi, vi, wi) = (
                particles.position[i],
                particles.velocity[i],
                particles.angular_velocity[i],
            );
            let old = &history[grain];
            let mut count = 0;
            let mut add = |partner: u32,
                           normal: Vector,
                           overlap: Real,
                           partner_point_velocity: Vector,
                           partner_spin: Real,
                           constants: &ContactConstants,
                           rolling: Option<&RollingConstants>,
                           f: &mut Vector,
                           tau: &mut Real| {
                // Velocity of i's contact point: v + ω × (r n), with ω × a = ω (−a_y, a_x).
                let arm = normal * radius;
                let own_point_velocity = vi + Vector::new(-arm.y, arm.x) * wi;
                let (displacement, spring) = old.kept_with(partner);
                let c = contact_force(
                    constants,
                    normal,
                    overlap,
                    partner_point_velocity - own_point_velocity,
                    displacement,
                    dt,
                );
                *f += c.force;
                *tau += cross(arm, c.tangential);
                let spring = rolling.map_or(0.0, |rolling| {
                    let m =
                        rolling_moment(rolling, c.normal_magnitude, wi - partner_spin, spring, dt);
                    *tau += m.torque;
                    m.spring
                });
                *overlap_max = overlap_max.max(overlap);
                if count < MAX_CONTACTS {
                    next.partner[count] = partner;
                    next.displacement[count] = c.displacement;
                    next.rolling[count] = spring;
                    count += 1;
                }
            };
            grid.for_each_neighbor_among(
                &particles.position,
                i,
                properties.diameter,
                |j| particles.phase[j] == Phase::Solid,
                |j, offset, distance| {
                    if distance <= 0.0 {
                        return;
                    }
                    let normal = offset / distance;
                    let arm = -normal * radius;
                    let wj = particles.angular_velocity[j];
                    let partner_velocity = particles.velocity[j] + Vector::new(-arm.y, arm.x) * wj;
                    add(
                        particles.id[j],
                        normal,
                        properties.diameter - distance,
                        partner_velocity,
                        wj,
                        &properties.grain,
                        rolling.map(|r| &r.grain),
                        f,
                        tau,
                    );
                },
            );
            for (k, segment) in walls.near(xi) {
                if let Some((normal, overlap, partner)) = wall_contact(xi, radius, k, segment) {
                    add(
                        partner,
                        normal,
                        overlap,
                        Vector::ZERO,
                        0.0,
                        &properties.wall,
                        rolling.map(|r| &r.wall),
                        f,
                        tau,
                    );
                }
            }
            // Only the slots past the contacts are emptied: a default history built
            // first and copied in (240 bytes a grain) cost half a per cent of weir
            // Case 2's step (perf: its copy's memmove 1.9 → 1.2 % of the samples,
            // the fill's memset 0.05 → 0.2 %).
            next.partner[count..].fill(NO_PARTNER);
            next.displacement[count..].fill(Vector::ZERO);
            next.rolling[count..].fill(0.0);
        });
}

/// Eqs. 3–4 by symplectic Euler for every grain: `v += Δt (F/m + g)`, `x += Δt v`,
/// `ω += Δt T / I`.
#[allow(
    clippy::too_many_arguments,
    reason = "a model over slices names each input"
)]
pub fn integrate_grains(
    properties: &SandProperties,
    grain_of_id: &[u32],
    slot_of_grain: &[u32],
    contact_force: &[Vector],
    external_force: &[Vector],
    torque: &[Real],
    gravity: Vector,
    dt: Real,
    particles: &mut ParticleBuffers,
) {
    let inverse_mass = 1.0 / properties.mass;
    let inverse_inertia = 1.0 / properties.inertia;
    let p = &mut *particles;
    // In gather form over the slots, each grain's slot finding its grain: the grains
    // are scattered over the slots, and one by one, on one core, the update was 5 %
    // of weir Case 2's DEM stage.
    p.velocity
        .par_iter_mut()
        .with_min_len(SCAN_CHUNK)
        .zip(p.position.par_iter_mut())
        .zip(p.angular_velocity.par_iter_mut())
        .zip(p.phase.par_iter())
        .zip(p.id.par_iter())
        .enumerate()
        .for_each(|(i, ((((velocity, position), spin), &phase), &id))| {
            if phase != Phase::Solid {
                return;
            }
            let grain = grain_of_id[id as usize] as usize;
            if slot_of_grain[grain] as usize != i {
                return;
            }
            let acceleration =
                (contact_force[grain] + external_force[grain]) * inverse_mass + gravity;
            *velocity += acceleration * dt;
            *position += *velocity * dt;
            *spin += torque[grain] * inverse_inertia * dt;
        });
}

/// System, DEM contacts stage: `n_sub` sub-steps of contact search, contact forces and
/// integration of the grains; with the rolling resistance where the scene has it.
pub fn step_sand(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut dem: ResMut<DemState>,
    gravity: Option<Res<Gravity>>,
    rolling: Option<Res<RollingResistance>>,
    clock: Res<StepClock>,
) {
    let gravity = gravity.map_or(Vector::ZERO, |g| g.0);
    let dem = &mut *dem;
    let dt = clock.dt_s / dem.substeps as Real;
    for _ in 0..dem.substeps {
        refresh_neighbor_grid(&mut particles, &mut neighbors);
        dem.follow_grid(&particles, &neighbors);
        contact_forces(
            &neighbors.grid,
            &particles,
            &dem.properties,
            &dem.walls,
            &dem.slot_of_grain,
            &dem.history,
            rolling.as_deref(),
            dt,
            &mut dem.next_history,
            &mut dem.force,
            &mut dem.torque,
            &mut dem.max_overlap,
        );
        std::mem::swap(&mut dem.history, &mut dem.next_history);
        integrate_grains(
            &dem.properties,
            &dem.grain_of_id,
            &dem.slot_of_grain,
            &dem.force,
            &dem.external_force,
            &dem.torque,
            gravity,
            dt,
            &mut particles,
        );
    }
}

/// Kinetic energy of translation and of rotation of the grains present (J; spheres).
pub fn grain_energies(particles: &ParticleBuffers, dem: &DemState) -> (Real, Real) {
    let p = dem.properties;
    let slots = &dem.slot_of_grain;
    let sum = |term: &(dyn Fn(usize) -> Real + Sync)| {
        deterministic_sum(slots.len(), |g| {
            if slots[g] == NO_SLOT {
                0.0
            } else {
                term(slots[g] as usize)
            }
        })
    };
    let translation = 0.5 * p.mass * sum(&|i| particles.velocity[i].length_squared());
    let rotation = 0.5 * p.inertia * sum(&|i| particles.angular_velocity[i].powi(2));
    (translation, rotation)
}

/// Largest speed of the grains present (m/s).
pub fn max_grain_speed(particles: &ParticleBuffers, dem: &DemState) -> Real {
    dem.slot_of_grain
        .iter()
        .filter(|&&s| s != NO_SLOT)
        .map(|&s| particles.velocity[s as usize].length())
        .fold(0.0, Real::max)
}

/// Closest approach of a water particle to a grain centre at the start of a run, in
/// units of `(d + l0)/2`: the generated lattices keep about 0.8 (square water
/// lattice against the hexagonal bed), so this is closer than any generated pair.
pub const SETTLED_WATER_CLEARANCE: Real = 0.75;

/// Water particles (slots, ascending) closer than `clearance` (m) to a grain centre:
/// the water that grains settled into while the fluid was held still. The grid must
/// be current.
pub fn water_overlapping_grains(
    particles: &ParticleBuffers,
    neighbors: &NeighborGrid,
    dem: &DemState,
    clearance: Real,
) -> Vec<usize> {
    let mut inside = vec![false; particles.len()];
    for &slot in dem.slot_of_grain.iter().filter(|&&s| s != NO_SLOT) {
        neighbors.grid.for_each_neighbor(
            &particles.position,
            slot as usize,
            clearance,
            |j, _, _| {
                if particles.phase[j] == Phase::Fluid {
                    inside[j] = true;
                }
            },
        );
    }
    (0..particles.len()).filter(|&j| inside[j]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bounding_box_cull_never_drops_a_contact() {
        // Sloped and axis-aligned segments, both vertex kinds; points on a fine grid
        // around them, including the ones whose contact is just at `r`.
        let segments = [
            WallSegment {
                a: Vector::new(0.0, 0.0),
                b: Vector::new(0.1, 0.03),
                start_vertex: true,
            },
            WallSegment {
                a: Vector::new(0.1, 0.03),
                b: Vector::new(0.1, -0.05),
                start_vertex: false,
            },
            WallSegment {
                a: Vector::new(0.2, 0.0),
                b: Vector::new(0.0, 0.0),
                start_vertex: true,
            },
        ];
        let r = 0.0025;
        let mut contacts = 0;
        for (k, segment) in segments.iter().enumerate() {
            for ix in -40..=240 {
                for iy in -120..=80 {
                    let p = Vector::new(ix as Real, iy as Real) * 1.0e-3 * 0.999;
                    let culled = wall_contact(p, r, k, segment);
                    assert_eq!(culled, segment_contact(p, r, k, segment), "{p} {k}");
                    contacts += culled.is_some() as usize;
                }
            }
        }
        assert!(contacts > 500, "the grid reaches the contacts ({contacts})");
    }

    /// The segments near a grain give the contacts of every segment, in their order,
    /// at every reach of the grain queries; and they are few.
    #[test]
    fn the_walls_near_a_grain_hold_all_its_wall_contacts() {
        let diameter = 0.005;
        let polyline = [
            Vector::new(-0.1, 0.12),
            Vector::new(-0.1, 0.02),
            Vector::new(0.03, 0.02),
            Vector::new(0.03, 0.0),
            Vector::new(0.13, 0.0),
            Vector::new(0.13, -0.08),
            Vector::new(0.92, -0.08),
            Vector::new(0.92, -0.04),
            Vector::new(1.22, -0.04086),
        ];
        let walls = GrainWalls::new(wall_segments(&[polyline.to_vec()]), diameter);
        let (mut contacts, mut near, mut points) = (0, 0, 0);
        for ix in -120..1240 {
            for iy in -100..140 {
                let p = Vector::new(ix as Real, iy as Real) * 1.0e-3 * 0.99937;
                for reach in [0.5 * diameter, 0.505 * diameter, diameter] {
                    let found = |segments: &mut dyn Iterator<Item = (usize, &WallSegment)>| {
                        segments
                            .filter_map(|(k, s)| wall_contact(p, reach, k, s))
                            .collect::<Vec<_>>()
                    };
                    let every = found(&mut walls.segments().iter().enumerate());
                    assert_eq!(found(&mut walls.near(p)), every, "{p} at {reach} m");
                    contacts += every.len();
                }
                near += walls.near(p).count();
                points += 1;
            }
        }
        assert!(contacts > 10_000, "the points reach the walls ({contacts})");
        assert!(
            near < points / 4,
            "{near} segments near {points} points, of 8"
        );
    }

    #[test]
    fn sphere_mass_and_inertia() {
        let (m, i) = SandProperties::sphere(0.005, 2650.0);
        assert!((m - 2650.0 * std::f64::consts::PI * 1.25e-7 / 6.0).abs() < 1e-15);
        assert!((i - m * 2.5e-5 / 10.0).abs() < 1e-18);
    }

    #[test]
    fn floor_contact_pushes_up_and_caps_at_convex_corners() {
        // Floor walked left to right: solid below.
        let floor = WallSegment {
            a: Vector::new(-1.0, 0.0),
            b: Vector::new(1.0, 0.0),
            start_vertex: true,
        };
        let (normal, overlap, _) = wall_contact(Vector::new(0.2, 0.004), 0.005, 0, &floor).unwrap();
        assert!((normal - Vector::new(0.0, -1.0)).length() < 1e-12);
        assert!((overlap - 0.001).abs() < 1e-12);
        assert!(wall_contact(Vector::new(0.2, 0.006), 0.005, 0, &floor).is_none());
        // Beyond the start vertex, the vertex itself is the contact.
        let (normal, overlap, partner) =
            wall_contact(Vector::new(-1.003, 0.003), 0.005, 0, &floor).unwrap();
        assert_eq!(partner, WALL_PARTNER + 1);
        assert!((overlap - (0.005 - 0.003 * 2f64.sqrt())).abs() < 1e-12);
        assert!((normal - Vector::new(1.0, -1.0).normalize()).length() < 1e-12);
    }
}
