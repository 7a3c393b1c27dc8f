//! The solver's structure-of-arrays copy of the particle entities.
//!
//! The engine gathers the components of every particle into these buffers, the models
//! compute on the slices (in cell-sorted order, in parallel, each particle writing only
//! its own slot), and the engine scatters the results back. The buffers are the live
//! state of a step; the components are the state of the `World`, which the engine
//! brings up to date ([`ComponentSync`]):
//!
//! - at every step, when some system of the step reads or writes particle components
//!   (or may, through deferred commands): it then sees them current, and its edits are
//!   taken into account at the next step;
//! - otherwise, only when the `World` is observed or handed out (outputs, checkpoints,
//!   the end of the run, [`sync_components`]), as physics engines write their bodies
//!   back to the ECS once per frame and not per sub-step. A step whose systems work on
//!   the buffers alone then copies nothing: the copies in and out were 8 % of the dam
//!   break's step.
//!
//! Either way the numbers are the same to the bit: the copies are exact.

use std::sync::atomic::AtomicBool;

use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemState;
use rayon::prelude::*;

use crate::components::{
    AngularVelocity, BedBound, BufferSlot, ParticleBundle, ParticleId, Phase, Position, Pressure,
    Velocity,
};
use crate::emps::number_density::Nearest;
use crate::neighbors::NeighborGrid;
use crate::parallel::MIN_PARTICLES_PER_TASK;
use crate::real::{Real, Vector};

/// How a particle takes part in the E-MPS fluid model (eqs. 8–12).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum FluidRole {
    /// Moves with the fluid; has number density, pressure and pressure gradient.
    Fluid,
    /// Fixed (or bed-bound) boundary: counts in the number density, carries pressure
    /// (eq. 9 from its own number density) and enters the gradient of its fluid
    /// neighbours; its velocity enters the viscosity (no-slip).
    Wall,
    /// Fills the neighbourhood of wall particles: counts in the number density and in
    /// the viscosity (at rest), carries no pressure.
    Dummy,
    /// Not seen by the fluid (a sand grain released from the bed).
    Ignored,
}

impl FluidRole {
    /// Whether the particle contributes to its neighbours' number density (eq. 8).
    #[inline]
    pub fn counts_in_number_density(self) -> bool {
        !matches!(self, FluidRole::Ignored)
    }

    /// Whether some particle of `roles` is [`FluidRole::Ignored`]: a pass over the
    /// water's neighbours that finds none (water alone, or all the sand on the bed)
    /// needs no filter.
    pub fn any_ignored(roles: &[FluidRole]) -> bool {
        crate::parallel::any_of(roles, |&role| role == FluidRole::Ignored)
    }

    /// Whether the particle carries pressure (eq. 9) and enters the gradient (eq. 11).
    #[inline]
    pub fn carries_pressure(self) -> bool {
        matches!(self, FluidRole::Fluid | FluidRole::Wall)
    }
}

/// Cell-sorted structure-of-arrays buffers of all particles.
#[derive(Resource, Default, Debug, serde::Serialize, serde::Deserialize)]
pub struct ParticleBuffers {
    /// Entity of each slot (not saved in checkpoints: entities are re-created on
    /// resume and found again by particle id).
    #[serde(skip)]
    pub entity: Vec<Entity>,
    /// Stable particle id of each slot.
    pub id: Vec<u32>,
    /// Phase of each slot.
    pub phase: Vec<Phase>,
    /// Role in the fluid model, derived from phase and bed-bound flag at gather.
    pub role: Vec<FluidRole>,
    /// Share of its full influence that the particle exerts on the fluid, in the number
    /// density and the pressure gradient: 1, except while a re-deposited grain grows
    /// into the bed (0 → 1, [`crate::coupling::redeposition`]), so that a wall never
    /// appears at once inside the water.
    pub wall_presence: Vec<Real>,
    /// Bed-bound flag (sand).
    pub bed_bound: Vec<bool>,
    /// Position (m).
    pub position: Vec<Vector>,
    /// Velocity (m/s).
    pub velocity: Vec<Vector>,
    /// Angular velocity of grains (rad/s); zero for the other phases.
    pub angular_velocity: Vec<Real>,
    /// Acceleration of the step (m/s²): the explicit part (gravity, viscosity) up to
    /// the predictor, then the pressure acceleration `−∇P/ρ0` (eq. 11) up to the
    /// corrector. One buffer for both: each is dead when the other is written, and a
    /// second cost 16 bytes per particle.
    pub acceleration: Vec<Vector>,
    /// Particle number density (eq. 6/8), dimensionless.
    pub number_density: Vec<Real>,
    /// Pressure (Pa).
    pub pressure: Vec<Real>,
    /// The fluid particle closest to its nearest neighbour seen by the water, up to
    /// the density radius, at the pressure evaluation of this step; `None` before it
    /// or without fluid.
    pub nearest_neighbor: Option<Nearest>,
    /// Scratch of the number-density pass: walls within the gradient radius of the
    /// water ([`crate::emps::number_density::DryWalls`]). All clear
    /// between passes, so never permuted nor saved; the pressure stage sizes it.
    #[serde(skip)]
    pub wet_wall: Vec<AtomicBool>,
    /// Slot of each gather-time slot after this step's re-sorts (None: no re-sort).
    pub slot_remap: Option<Vec<u32>>,
    /// Set when the particle set changed and the slots must be rebuilt from the World.
    pub needs_regather: bool,
    /// Entities that a system of this step removed ([`Self::remove_at_step_end`]):
    /// despawned by the scatter.
    #[serde(skip)]
    pub pending_removal: Vec<Entity>,
    /// Particles that a system of this step added ([`Self::spawn_at_step_end`]):
    /// spawned by the scatter, gathered at the next step.
    #[serde(skip)]
    pub pending_spawn: Vec<ParticleBundle>,
    /// `n0/ns0` of eq. 8: number-density factor of bed-bound sand.
    pub bed_density_scale: Real,
    /// Whether bed-bound sand is a wall for the water (effect `bed_as_wall`).
    pub bed_is_wall: bool,
}

/// Role of a particle in the fluid model: bed-bound sand is a wall for the water
/// (with the number-density factor of eq. 8,
/// [`crate::emps::number_density::contribution_factors`]), released sand is not seen
/// by it.
#[inline]
pub fn fluid_role(phase: Phase, bed_bound: bool, bed_is_wall: bool) -> FluidRole {
    match (phase, bed_bound && bed_is_wall) {
        (Phase::Fluid, _) => FluidRole::Fluid,
        (Phase::Wall, _) => FluidRole::Wall,
        (Phase::DummyWall, _) => FluidRole::Dummy,
        (Phase::Solid, true) => FluidRole::Wall,
        (Phase::Solid, false) => FluidRole::Ignored,
    }
}

/// How far the particle components of the `World` follow the buffers (see the
/// module's doc).
#[derive(Resource, Clone, Debug, PartialEq, Eq)]
pub struct ComponentSync {
    /// Scatter and gather at every step: some system of the step or of the
    /// observations accesses particle components, or may through deferred commands.
    /// The safe default; the engine clears it when no system needs it.
    pub every_step: bool,
    /// The components lag the buffers: the scatters since the last sync wrote nothing.
    pub behind: bool,
    /// The components were edited, or particles spawned or despawned, since the last
    /// gather: the next gather copies them.
    pub edited: bool,
}

impl Default for ComponentSync {
    fn default() -> Self {
        Self {
            every_step: true,
            behind: false,
            edited: true,
        }
    }
}

/// Components that the gather reads.
pub type GatherQuery<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static ParticleId,
        &'static Phase,
        &'static BedBound,
        &'static mut BufferSlot,
        &'static Position,
        &'static Velocity,
    ),
>;

/// The grains' spin, which the gather and the scatter copy along with the rest.
pub type SpinQuery<'w, 's> = Query<'w, 's, (&'static BufferSlot, &'static mut AngularVelocity)>;

/// Components that the scatter writes.
pub type ScatterQuery<'w, 's> = Query<
    'w,
    's,
    (
        &'static mut BufferSlot,
        &'static mut Position,
        &'static mut Velocity,
        &'static mut Pressure,
        &'static mut BedBound,
    ),
>;

const TABLE_COMPONENTS: &str = "particle components are table components";

/// System, first of the step: copies the particle components into their slots, when
/// they may differ from the buffers ([`ComponentSync`]), and derives each slot's role.
/// When particles were spawned or despawned, rebuilds the slots from scratch (existing
/// particles in their previous order, new ones by id) and forces a neighbour rebuild.
pub fn gather_particles(
    mut particles: ResMut<ParticleBuffers>,
    mut neighbors: ResMut<NeighborGrid>,
    mut sync: ResMut<ComponentSync>,
    mut queries: ParamSet<(GatherQuery, ScatterQuery, SpinQuery)>,
) {
    let p = &mut *particles;
    // Measured in the last step, and its slot may be void after a regather.
    p.nearest_neighbor = None;
    if sync.every_step || sync.edited {
        // Edits, spawns or despawns made while the components lagged: the others
        // catch up first, so that the copy below reads the buffers' own state.
        if sync.behind {
            write_back(p, &mut queries.p1());
            write_back_spin(p, &mut queries.p2());
        }
        *sync = ComponentSync {
            behind: false,
            edited: false,
            ..*sync
        };
        let query = &mut queries.p0();
        if !copy_components(p, query) {
            regather(p, query);
            neighbors.force_rebuild = true;
        }
        for (slot, spin) in &queries.p2() {
            p.angular_velocity[slot.0 as usize] = spin.0;
        }
    }
    // The lists of the water and the walls leave out the grains it ignores
    // (`refresh_neighbor_grid`): one that re-joined the bed must be listed again.
    neighbors.force_rebuild |= derive_roles(p);
}

/// Copies the components into the slots they name, after this step's re-sorts; false
/// when the slots no longer match the buffers (particles spawned or despawned).
fn copy_components(p: &mut ParticleBuffers, query: &mut GatherQuery) -> bool {
    let remap = p.slot_remap.take();
    let n = p.len();
    let mut seen = 0usize;
    let mut consistent = !p.needs_regather;
    for (_, _, _, _, mut slots, _, _) in query.contiguous_iter_mut().expect(TABLE_COMPONENTS) {
        for slot in slots.bypass_change_detection() {
            if let Some(remap) = &remap
                && (slot.0 as usize) < remap.len()
            {
                slot.0 = remap[slot.0 as usize];
            }
            consistent &= (slot.0 as usize) < n;
            seen += 1;
        }
    }
    if !consistent || seen != n {
        return false;
    }
    for (_, _, phases, beds, slots, positions, velocities) in
        query.contiguous_iter().expect(TABLE_COMPONENTS)
    {
        for k in 0..slots.len() {
            let s = slots[k].0 as usize;
            p.position[s] = positions[k].0;
            p.velocity[s] = velocities[k].0;
            p.phase[s] = phases[k];
            p.bed_bound[s] = beds[k].0;
        }
    }
    true
}

/// Every slot's role from its phase and bed-bound flag, its full wall presence, and a
/// zero acceleration; returns whether some grain that the water ignored is seen again.
fn derive_roles(p: &mut ParticleBuffers) -> bool {
    let bed_is_wall = p.bed_is_wall;
    // A boolean or: the same whatever the split.
    p.role
        .par_iter_mut()
        .with_min_len(crate::parallel::SCAN_CHUNK)
        .zip(&mut p.wall_presence)
        .zip(&mut p.acceleration)
        .zip(&p.phase)
        .zip(&p.bed_bound)
        .map(|((((role, presence), acceleration), &phase), &bed)| {
            let derived = fluid_role(phase, bed, bed_is_wall);
            let seen_again = (*role == FluidRole::Ignored) & (derived != FluidRole::Ignored);
            *role = derived;
            *presence = 1.0;
            *acceleration = Vector::ZERO;
            seen_again
        })
        .reduce(|| false, |a, b| a | b)
}

/// Rebuilds every slot from the World: particles that had a slot keep their relative
/// order, new ones follow by id, so the layout never depends on table order.
fn regather(p: &mut ParticleBuffers, query: &mut GatherQuery) {
    let mut all: Vec<(u32, u32, Entity)> = query
        .iter()
        .map(|(entity, id, _, _, slot, _, _)| (slot.0, id.0, entity))
        .collect();
    let n = all.len();
    let previous = p.len() as u32;
    all.sort_unstable_by_key(|&(slot, id, _)| {
        if slot < previous {
            (0, slot, id)
        } else {
            (1, id, id)
        }
    });
    p.resize(n);
    p.entity.truncate(n);
    for (new_slot, &(_, _, entity)) in all.iter().enumerate() {
        let (_, id, phase, bed, mut slot, position, velocity) =
            query.get_mut(entity).expect("entity was just listed");
        slot.0 = new_slot as u32;
        p.entity[new_slot] = entity;
        p.id[new_slot] = id.0;
        p.phase[new_slot] = *phase;
        p.bed_bound[new_slot] = bed.0;
        p.position[new_slot] = position.0;
        p.velocity[new_slot] = velocity.0;
    }
    p.slot_remap = None;
    p.needs_regather = false;
}

/// System, last of the step: despawns the particles that the step removed, and writes
/// the state (position, velocity, pressure, bed-bound flag) back to the components
/// when they must follow every step ([`ComponentSync`]); otherwise leaves them behind
/// until the next sync.
pub fn scatter_particles(
    mut commands: Commands,
    mut particles: ResMut<ParticleBuffers>,
    mut sync: ResMut<ComponentSync>,
    mut queries: ParamSet<(ScatterQuery, SpinQuery)>,
) {
    let p = &mut *particles;
    if !p.pending_spawn.is_empty() {
        commands.spawn_batch(std::mem::take(&mut p.pending_spawn));
        sync.edited = true;
    }
    if !p.pending_removal.is_empty() {
        for entity in p.pending_removal.drain(..) {
            commands.entity(entity).despawn();
        }
        sync.edited = true;
    }
    if sync.every_step || sync.edited {
        write_back(p, &mut queries.p0());
        write_back_spin(p, &mut queries.p1());
        sync.behind = false;
    } else {
        sync.behind = true;
    }
}

/// Brings the particle components of `world` up to date with the buffers, if they lag.
pub fn sync_components(world: &mut World) {
    if !world
        .get_resource::<ComponentSync>()
        .is_some_and(|s| s.behind)
    {
        return;
    }
    let mut state =
        SystemState::<(ResMut<ParticleBuffers>, ParamSet<(ScatterQuery, SpinQuery)>)>::new(world);
    let (mut particles, mut queries) = state
        .get_mut(world)
        .expect("the buffers and the particle components exist");
    write_back(&mut particles, &mut queries.p0());
    write_back_spin(&particles, &mut queries.p1());
    world.resource_mut::<ComponentSync>().behind = false;
}

/// Writes position, velocity, pressure and bed-bound flag back to the components, and
/// moves each entity's slot along with the re-sorts since the last write.
fn write_back(p: &mut ParticleBuffers, query: &mut ScatterQuery) {
    let remap = p.slot_remap.take();
    for (mut slots, mut positions, mut velocities, mut pressures, mut beds) in
        query.contiguous_iter_mut().expect(TABLE_COMPONENTS)
    {
        // In table order, each row reading its slot: a gather, so in parallel.
        let chunk = MIN_PARTICLES_PER_TASK;
        slots
            .bypass_change_detection()
            .par_chunks_mut(chunk)
            .zip(positions.bypass_change_detection().par_chunks_mut(chunk))
            .zip(velocities.bypass_change_detection().par_chunks_mut(chunk))
            .zip(pressures.bypass_change_detection().par_chunks_mut(chunk))
            .zip(beds.bypass_change_detection().par_chunks_mut(chunk))
            .for_each(|((((slots, positions), velocities), pressures), beds)| {
                for k in 0..slots.len() {
                    // Spawned since the last gather (inflow): the next gather places it.
                    if slots[k] == BufferSlot::UNASSIGNED {
                        continue;
                    }
                    if let Some(remap) = &remap {
                        slots[k].0 = remap[slots[k].0 as usize];
                    }
                    let s = slots[k].0 as usize;
                    positions[k].0 = p.position[s];
                    velocities[k].0 = p.velocity[s];
                    pressures[k].0 = p.pressure[s];
                    beds[k].0 = p.bed_bound[s];
                }
            });
    }
}

/// Writes the grains' spin back, after [`write_back`] has moved their slots.
fn write_back_spin(p: &ParticleBuffers, spins: &mut SpinQuery) {
    for (slot, mut spin) in spins {
        if *slot != BufferSlot::UNASSIGNED {
            spin.bypass_change_detection().0 = p.angular_velocity[slot.0 as usize];
        }
    }
}

impl ParticleBuffers {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// Whether there is no particle.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Resizes every column to `n` particles (new slots zeroed).
    pub fn resize(&mut self, n: usize) {
        self.entity.resize(n, Entity::PLACEHOLDER);
        self.id.resize(n, 0);
        self.phase.resize(n, Phase::Fluid);
        self.role.resize(n, FluidRole::Fluid);
        self.wall_presence.resize(n, 1.0);
        self.bed_bound.resize(n, false);
        self.position.resize(n, Vector::ZERO);
        self.velocity.resize(n, Vector::ZERO);
        self.angular_velocity.resize(n, 0.0);
        self.acceleration.resize(n, Vector::ZERO);
        self.number_density.resize(n, 0.0);
        self.pressure.resize(n, 0.0);
    }

    /// Reorders every column so that new slot `k` holds old slot `order[k]`, and
    /// records the move in [`Self::slot_remap`] so that the scatter can update the
    /// entities' slots.
    pub fn permute(&mut self, order: &[u32]) {
        assert_eq!(order.len(), self.len(), "permutation of the wrong length");
        let cycles = Cycles::of(order);
        // Twelve columns, one permutation: the columns in parallel, each in place.
        rayon::scope(|scope| {
            let cycles = &cycles;
            scope.spawn(|_| cycles.apply(&mut self.entity));
            scope.spawn(|_| cycles.apply(&mut self.id));
            scope.spawn(|_| cycles.apply(&mut self.phase));
            scope.spawn(|_| cycles.apply(&mut self.role));
            scope.spawn(|_| cycles.apply(&mut self.wall_presence));
            scope.spawn(|_| cycles.apply(&mut self.bed_bound));
            scope.spawn(|_| cycles.apply(&mut self.position));
            scope.spawn(|_| cycles.apply(&mut self.velocity));
            scope.spawn(|_| cycles.apply(&mut self.angular_velocity));
            scope.spawn(|_| cycles.apply(&mut self.acceleration));
            scope.spawn(|_| cycles.apply(&mut self.number_density));
            scope.spawn(|_| cycles.apply(&mut self.pressure));
        });
        // Freed before the inverse is allocated: each is 4 bytes per particle, at the
        // heap's peak.
        drop(cycles);
        let mut inverse = vec![0u32; order.len()];
        for (new, &old) in order.iter().enumerate() {
            inverse[old as usize] = new as u32;
        }
        if let Some(nearest) = &mut self.nearest_neighbor {
            nearest.slot = inverse[nearest.slot] as usize;
        }
        // remap[g] was the slot of gather-slot g; it now lives at inverse(order)[remap[g]]:
        // the first re-sort since the gather is the inverse itself.
        match &mut self.slot_remap {
            None => self.slot_remap = Some(inverse),
            Some(remap) => {
                for slot in remap.iter_mut() {
                    *slot = inverse[*slot as usize];
                }
            }
        }
    }

    /// Removes the particle in `slot` from the simulation at the end of the step (the
    /// scatter despawns its entity; the buffers keep it until the next gather).
    /// Returns false when it was already removed this step.
    pub fn remove_at_step_end(&mut self, slot: usize) -> bool {
        let entity = self.entity[slot];
        let new = !self.pending_removal.contains(&entity);
        if new {
            self.pending_removal.push(entity);
        }
        new
    }

    /// Adds `particle` to the simulation at the end of the step (the scatter spawns
    /// it; the next gather gives it a slot).
    pub fn spawn_at_step_end(&mut self, particle: ParticleBundle) {
        self.pending_spawn.push(particle);
    }

    /// Count of particles of `phase`.
    pub fn count(&self, phase: Phase) -> usize {
        self.phase.iter().filter(|&&p| p == phase).count()
    }
}

/// The cycles of a permutation `order` (new slot `k` holds old slot `order[k]`),
/// found once and applied to every column: slot `slots[b]` takes the value of slot
/// `slots[b + 1]`, and so on along each cycle, whose last slot takes the first's old
/// value. Fixed slots are left out. In place: a copy of a column would be the step's
/// heap peak.
struct Cycles {
    /// The slots of every cycle of length two or more, one cycle after the other.
    slots: Vec<u32>,
    /// End (in `slots`) of each cycle.
    ends: Vec<u32>,
}

impl Cycles {
    fn of(order: &[u32]) -> Self {
        let mut done = vec![false; order.len()];
        let (mut slots, mut ends) = (Vec::new(), Vec::new());
        for start in 0..order.len() {
            if done[start] || order[start] as usize == start {
                continue;
            }
            let mut k = start;
            while !done[k] {
                done[k] = true;
                slots.push(k as u32);
                k = order[k] as usize;
            }
            ends.push(slots.len() as u32);
        }
        Self { slots, ends }
    }

    /// Gathers `column[order[k]]` into slot `k`, for every `k`.
    fn apply<T: Copy>(&self, column: &mut [T]) {
        let mut begin = 0;
        for &end in &self.ends {
            let cycle = &self.slots[begin..end as usize];
            let first = column[cycle[0] as usize];
            for pair in cycle.windows(2) {
                column[pair[0] as usize] = column[pair[1] as usize];
            }
            column[cycle[cycle.len() - 1] as usize] = first;
            begin = end as usize;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_in_place_permutation_is_the_gather() {
        let n = 1000;
        // k -> (37 k + 11) mod n: a permutation (37 and 1000 are coprime).
        let order: Vec<u32> = (0..n).map(|k| ((k * 37 + 11) % n) as u32).collect();
        let column: Vec<f64> = (0..n).map(|k| k as f64 * 0.5).collect();
        let expected: Vec<f64> = order.iter().map(|&k| column[k as usize]).collect();
        let mut permuted = column.clone();
        Cycles::of(&order).apply(&mut permuted);
        assert_eq!(permuted, expected);
        let identity: Vec<u32> = (0..n as u32).collect();
        let none = Cycles::of(&identity);
        assert!(none.ends.is_empty());
        none.apply(&mut permuted);
        assert_eq!(permuted, expected);
        // A swap and a fixed slot.
        let mut three = vec![10, 20, 30];
        Cycles::of(&[1, 0, 2]).apply(&mut three);
        assert_eq!(three, [20, 10, 30]);
    }

    #[test]
    fn a_grain_that_the_water_sees_again_forces_a_neighbour_rebuild() {
        use crate::components::ParticleBundle;
        use crate::neighbors::CellGrid;
        let mut world = World::new();
        world.insert_resource(ParticleBuffers {
            bed_density_scale: 1.0,
            bed_is_wall: true,
            ..Default::default()
        });
        world.insert_resource(ComponentSync::default());
        world.insert_resource(NeighborGrid::new(CellGrid::new(
            Vector::ZERO,
            Vector::splat(1.0),
            0.1,
            0.01,
        )));
        world.spawn(ParticleBundle::at_rest(
            0,
            Phase::Fluid,
            Vector::new(0.1, 0.1),
        ));
        let mut grain = ParticleBundle::at_rest(1, Phase::Solid, Vector::new(0.12, 0.1));
        grain.bed_bound = BedBound(false);
        world.spawn(grain);
        let mut schedule = Schedule::default();
        schedule.add_systems(gather_particles);
        let rebuild_after_gather = |world: &mut World, schedule: &mut Schedule| {
            world.resource_mut::<NeighborGrid>().force_rebuild = false;
            schedule.run(world);
            world.resource::<NeighborGrid>().force_rebuild
        };
        assert!(
            rebuild_after_gather(&mut world, &mut schedule),
            "new particles"
        );
        assert!(
            !rebuild_after_gather(&mut world, &mut schedule),
            "nothing changed"
        );
        // The grain re-joins the bed: a wall for the water, which its lists left out.
        for mut bed in world.query::<&mut BedBound>().iter_mut(&mut world) {
            bed.0 = true;
        }
        assert!(
            rebuild_after_gather(&mut world, &mut schedule),
            "seen again"
        );
        assert!(!rebuild_after_gather(&mut world, &mut schedule), "once");
        // Leaving the bed needs no rebuild: the water skips what it ignores.
        for mut bed in world.query::<&mut BedBound>().iter_mut(&mut world) {
            bed.0 = false;
        }
        assert!(!rebuild_after_gather(&mut world, &mut schedule), "released");
    }

    #[test]
    fn permutations_compose_into_the_slot_remap() {
        let mut b = ParticleBuffers::default();
        b.resize(4);
        b.id = vec![10, 11, 12, 13];
        b.permute(&[2, 0, 3, 1]); // ids 12 10 13 11
        b.permute(&[1, 3, 0, 2]); // ids 10 11 12 13 → back to start
        assert_eq!(b.id, vec![10, 11, 12, 13]);
        assert_eq!(b.slot_remap, Some(vec![0, 1, 2, 3]));
        b.slot_remap = None;
        b.permute(&[3, 2, 1, 0]);
        // gather-slot 0 (id 10) now lives at slot 3.
        assert_eq!(b.slot_remap, Some(vec![3, 2, 1, 0]));
        assert_eq!(b.id[3], 10);
    }
}
