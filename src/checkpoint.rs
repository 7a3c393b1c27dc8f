//! Checkpoint and resume: `DIR/checkpoint.bin` holds everything a run needs to go on
//! exactly as if it had never stopped.
//!
//! A checkpoint is taken at a step boundary. It holds
//!
//! - the scene as resolved (overrides applied), with the text and path of its file;
//! - every particle entity's components, by particle id;
//! - every resource that changes during a run, as each plug-in declared it with
//!   [`crate::plugin::SimulationBuilder::checkpoint`] (the core's buffers in their
//!   cell-sorted order, the neighbour grid, the DEM contact history, the inflow's
//!   travelled distance, the outputs' written lengths …);
//! - the run loop's own state ([`RunState`]).
//!
//! Resuming rebuilds the simulation from the scene (schedules, constants), then
//! replaces its particles and its declared resources by the saved ones. Since the
//! solver's results depend only on that state — and on the order of the buffers,
//! which is part of it — a resumed run computes bit for bit what the uninterrupted run
//! computes. The outputs are cut back to their length at the checkpoint and continued
//! (see [`crate::outputs`] and the recorder), so they too are byte-identical.
//!
//! Values are stored with `postcard`: floating-point numbers as their exact bits.
//! The file is written next to its final name and renamed into place, so a crash
//! while writing leaves the previous checkpoint intact.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bevy_ecs::prelude::{Component, Entity, Resource, With, World};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::scene::{Scene, SceneSource};
use scour_systems::components::{
    BedBound, BufferSlot, ParticleBundle, ParticleId, Phase, Position, Pressure, Velocity,
};
use scour_systems::particles::ParticleBuffers;
use scour_systems::real::{Real, Vector};

/// Name of the checkpoint in the output directory.
pub const FILE_NAME: &str = "checkpoint.bin";

/// Format tag: a checkpoint of another format is refused, not misread. Postcard is
/// not self-describing, so every change of a checkpointed resource's fields is a new
/// format (2: the neighbour grid's inner radius, the scene's `neighbor_lists`; 3: the
/// buffers without their own pressure acceleration and number-density factor, the
/// grid without its sort keys; 4: the closest pair instead of a distance per
/// particle; 5: the grid's contact radius, the cells of the grains' walls).
const FORMAT: &str = "scour-checkpoint/6";

/// The file's first bytes; a CRC-32 of the encoded checkpoint follows (little-endian),
/// then the checkpoint, so that a damaged file is told from one of another version.
const MAGIC: &[u8; 8] = b"SCOURCKP";

type SaveFn = fn(&World) -> Result<Vec<u8>, postcard::Error>;
type LoadFn = fn(&mut World, &[u8]) -> Result<(), postcard::Error>;

/// One piece of run state: a resource, or a component of the particle entities.
struct Entry {
    name: &'static str,
    save: SaveFn,
    load: LoadFn,
}

/// The run state the plug-ins declared, in declaration order.
#[derive(Resource, Default)]
pub struct CheckpointRegistry {
    entries: Vec<Entry>,
}

impl CheckpointRegistry {
    /// Declares resource `R` as run state (no-op if already declared).
    pub fn resource<R: Resource + Serialize + DeserializeOwned>(&mut self) {
        self.add(Entry {
            name: std::any::type_name::<R>(),
            save: |world| postcard::to_stdvec(world.resource::<R>()),
            load: |world, bytes| {
                world.insert_resource(postcard::from_bytes::<R>(bytes)?);
                Ok(())
            },
        });
    }

    /// Declares component `C` of the particle entities as run state: saved by
    /// particle id, put back on the re-created entities.
    pub fn component<C: Component + Serialize + DeserializeOwned>(&mut self) {
        self.add(Entry {
            name: std::any::type_name::<C>(),
            save: |world| {
                let mut values: Vec<(u32, &C)> = world
                    .try_query::<(&ParticleId, &C)>()
                    .map(|mut q| q.iter(world).map(|(id, c)| (id.0, c)).collect())
                    .unwrap_or_default();
                values.sort_unstable_by_key(|&(id, _)| id);
                postcard::to_stdvec(&values)
            },
            load: |world, bytes| {
                let values: Vec<(u32, C)> = postcard::from_bytes(bytes)?;
                let entities = entities_by_id(world);
                for (id, value) in values {
                    if let Some(&entity) = entities.get(&id) {
                        world.entity_mut(entity).insert(value);
                    }
                }
                Ok(())
            },
        });
    }

    fn add(&mut self, entry: Entry) {
        if self.entries.iter().all(|e| e.name != entry.name) {
            self.entries.push(entry);
        }
    }
}

fn entities_by_id(world: &mut World) -> std::collections::HashMap<u32, Entity> {
    world
        .query::<(Entity, &ParticleId)>()
        .iter(world)
        .map(|(e, id)| (id.0, e))
        .collect()
}

/// The core components of every particle entity, by particle id (the components
/// that models add are declared with
/// [`crate::plugin::SimulationBuilder::checkpoint_component`]).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct ParticleSnapshot {
    id: Vec<u32>,
    phase: Vec<Phase>,
    position: Vec<Vector>,
    velocity: Vec<Vector>,
    pressure: Vec<Real>,
    bed_bound: Vec<bool>,
    slot: Vec<u32>,
}

/// The state of a simulation's `World`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WorldSnapshot {
    particles: ParticleSnapshot,
    /// Declared run state, `(type name, postcard bytes)` in declaration order.
    resources: Vec<(String, Vec<u8>)>,
}

/// Saves the particles and every declared piece of run state of `world`.
pub fn snapshot(world: &mut World) -> Result<WorldSnapshot> {
    let mut particles = ParticleSnapshot::default();
    let mut rows: Vec<_> = world
        .query::<(
            &ParticleId,
            &Phase,
            &Position,
            &Velocity,
            &Pressure,
            &BedBound,
            &BufferSlot,
        )>()
        .iter(world)
        .map(|(id, phase, x, v, p, bed, slot)| (id.0, *phase, x.0, v.0, p.0, bed.0, slot.0))
        .collect();
    rows.sort_unstable_by_key(|row| row.0);
    for (id, phase, x, v, p, bed, slot) in rows {
        particles.id.push(id);
        particles.phase.push(phase);
        particles.position.push(x);
        particles.velocity.push(v);
        particles.pressure.push(p);
        particles.bed_bound.push(bed);
        particles.slot.push(slot);
    }
    let registry = world.resource::<CheckpointRegistry>();
    let resources = registry
        .entries
        .iter()
        .map(|e| {
            (e.save)(world)
                .map(|bytes| (e.name.to_owned(), bytes))
                .with_context(|| format!("cannot save {}", e.name))
        })
        .collect::<Result<_>>()?;
    Ok(WorldSnapshot {
        particles,
        resources,
    })
}

/// Replaces the particles and the declared run state of `world` by the saved ones.
/// Every declared piece must be in the snapshot: a checkpoint of another plug-in set
/// is refused.
pub fn restore(world: &mut World, snapshot: &WorldSnapshot) -> Result<()> {
    let declared: Vec<(&'static str, LoadFn)> = world
        .resource::<CheckpointRegistry>()
        .entries
        .iter()
        .map(|e| (e.name, e.load))
        .collect();
    for (name, _) in &declared {
        if !snapshot.resources.iter().any(|(n, _)| n == name) {
            bail!(
                "the checkpoint has no `{name}`: it was written by another version of scour or with other plug-ins"
            );
        }
    }
    let existing: Vec<Entity> = world
        .query_filtered::<Entity, With<ParticleId>>()
        .iter(world)
        .collect();
    for entity in existing {
        world.despawn(entity);
    }
    let p = &snapshot.particles;
    for k in 0..p.id.len() {
        let mut bundle = ParticleBundle::at_rest(p.id[k], p.phase[k], p.position[k]);
        bundle.velocity = Velocity(p.velocity[k]);
        bundle.pressure = Pressure(p.pressure[k]);
        bundle.bed_bound = BedBound(p.bed_bound[k]);
        bundle.slot = BufferSlot(p.slot[k]);
        world.spawn(bundle);
    }
    for (name, load) in declared {
        let (_, bytes) = snapshot
            .resources
            .iter()
            .find(|(n, _)| n == name)
            .expect("checked above");
        load(world, bytes).with_context(|| format!("cannot read `{name}` from the checkpoint"))?;
    }
    // The buffers name entities, which were just re-created.
    let entities = entities_by_id(world);
    let mut buffers = world.resource_mut::<ParticleBuffers>();
    let ids = buffers.id.clone();
    buffers.entity = ids
        .iter()
        .map(|id| entities.get(id).copied().unwrap_or(Entity::PLACEHOLDER))
        .collect();
    Ok(())
}

/// The run loop's state at the checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunState {
    /// End time of the run (s).
    pub end_s: f64,
    /// Outputs written so far (the initial one included).
    pub outputs: u64,
    /// Next output time index of an adaptive time step (see
    /// the run loop's `OutputClock`).
    pub next_output: u64,
    /// Step at which the run started (after settling).
    pub first_step: u64,
    /// Wall-clock time of the step loop so far (s).
    pub wall_time_s: f64,
    /// The settling report of the start, for the summary.
    pub settling: Option<crate::run_info::SettlingReport>,
}

/// Contents of `checkpoint.bin`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Checkpoint {
    format: String,
    /// Version of scour that wrote it.
    pub scour_version: String,
    /// The scene file.
    pub scene_path: PathBuf,
    /// Its text.
    pub scene_text: String,
    /// The scene as resolved (RON: floats round-trip exactly).
    scene_ron: String,
    /// Run loop state.
    pub run: RunState,
    /// World state.
    pub world: WorldSnapshot,
}

impl Checkpoint {
    /// A checkpoint of `source`'s run.
    pub fn new(source: &SceneSource, run: RunState, world: WorldSnapshot) -> Result<Self> {
        Ok(Self {
            format: FORMAT.into(),
            scour_version: env!("CARGO_PKG_VERSION").into(),
            scene_path: source.path.clone(),
            scene_text: source.text.clone(),
            scene_ron: ron::to_string(&source.scene).context("cannot save the scene")?,
            run,
            world,
        })
    }

    /// The scene to rebuild the simulation from.
    pub fn scene_source(&self) -> Result<SceneSource> {
        let scene: Scene =
            ron::from_str(&self.scene_ron).context("the checkpoint's scene cannot be read back")?;
        Ok(SceneSource {
            path: self.scene_path.clone(),
            text: self.scene_text.clone(),
            scene,
        })
    }

    /// Writes `directory/checkpoint.bin` atomically (written aside, synced, renamed).
    pub fn write(&self, directory: &Path) -> Result<()> {
        let path = directory.join(FILE_NAME);
        let partial = directory.join(format!("{FILE_NAME}.partial"));
        let payload = postcard::to_stdvec(self).context("cannot encode the checkpoint")?;
        let mut bytes = Vec::with_capacity(MAGIC.len() + 4 + payload.len());
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
        let mut file = std::fs::File::create(&partial)
            .with_context(|| format!("cannot create {}", partial.display()))?;
        file.write_all(&bytes)
            .and_then(|()| file.sync_all())
            .with_context(|| format!("cannot write {}", partial.display()))?;
        std::fs::rename(&partial, &path)
            .with_context(|| format!("cannot rename {} into place", partial.display()))?;
        Ok(())
    }

    /// Reads `directory/checkpoint.bin`.
    pub fn read(directory: &Path) -> Result<Self> {
        let path = directory.join(FILE_NAME);
        let bytes = std::fs::read(&path).with_context(|| {
            format!(
                "cannot read {} (a run writes it when output.checkpoint_interval_s is set, and on Ctrl-C)",
                path.display()
            )
        })?;
        let payload = bytes
            .strip_prefix(MAGIC)
            .with_context(|| format!("{} is not a scour checkpoint", path.display()))?;
        let (checksum, payload) = payload
            .split_at_checked(4)
            .with_context(|| format!("{} is corrupt or truncated (no checksum)", path.display()))?;
        let checksum = u32::from_le_bytes(checksum.try_into().expect("four bytes"));
        if crc32fast::hash(payload) != checksum {
            bail!(
                "{} is corrupt or truncated (checksum mismatch): resume from an intact \
                 copy, or run the scene again",
                path.display()
            );
        }
        let checkpoint: Self = postcard::from_bytes(payload)
            .ok()
            .filter(|c: &Self| c.format == FORMAT)
            .with_context(|| {
                format!(
                    "{} is not a checkpoint of this version of scour ({FORMAT})",
                    path.display()
                )
            })?;
        Ok(checkpoint)
    }
}
