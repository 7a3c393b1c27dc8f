//! The recorder: `DIR/recording.mcap`, which Foxglove replays.
//!
//! Topics (log time = publish time = simulated time in ns from 0):
//!
//! - `/particles` — `foxglove.PointCloud` (protobuf), packed `x`, `y`, `speed`,
//!   `pressure` (float32), `phase`, `bed_bound` (uint8), frame `scour`, every
//!   `output.recording.particles_interval_s`;
//! - `/geometry` — `foxglove.SceneUpdate`, the walls as line strips, at t = 0;
//! - `/metrics` — JSON with a JSON schema, one message per `metrics.csv` row, every
//!   column that has a value (a NaN, such as a probe with nothing to measure, is left
//!   out of the message rather than written as `null`); the schema gives each column
//!   one type, `number`, since Foxglove's JSON-schema parser takes one type per field
//!   and drops a whole channel on a union such as `["number", "null"]`;
//! - `/bed` — `foxglove.SceneUpdate`, the current and the initial bed surface as line
//!   strips, with every metrics row (when the scene has `scour_metrics`);
//! - `/bed_profile` — JSON with a JSON schema, the same profile as numbers (`x_m`,
//!   `bed_y_m`, `initial_bed_y_m`, arrays of one length), for a Plot panel of the
//!   bed elevation against x;
//! - the scene file as an attachment, the resolved parameters as metadata
//!   `parameters`, the run's end as metadata `run` (status, steps, diagnosis).
//!
//! With `--live`, the writer thread hands every new message (not those a resumed
//! run copies from the previous file) to the live server after writing it, which
//! serves it under the same topic and schema ([`crate::live`]).
//!
//! Beside the file, `DIR/foxglove_layout.json`: a layout fitted to the scene
//! ([`crate::foxglove_layout`]).
//!
//! The step loop only copies a frame into a buffer and sends it down a bounded
//! channel; a writer thread encodes it and writes zstd chunks of about 1 MiB. The file
//! is finished (summary, indexes) whatever the end of the run: the `finish_recording`
//! system runs in the finish schedule, also after an instability or Ctrl-C.
//!
//! At a checkpoint the writer closes its chunk and flushes ([`flush_for_checkpoint`]),
//! so that every message before the checkpoint is on disk even if the run is then
//! killed. A resumed run writes the file anew: the same header records, then the
//! messages of the previous file up to the checkpoint, with the chunk breaks where the
//! checkpoints put them, then its own. MCAP writing is deterministic, so the file is
//! byte-identical to the one of an uninterrupted run.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use bevy_ecs::prelude::*;
use foxglove::Encode;
use foxglove::schemas::{
    Color, LinePrimitive, PackedElementField, Point3, PointCloud, Pose, Quaternion, SceneEntity,
    SceneUpdate, Timestamp, Vector3, line_primitive, packed_element_field::NumericType,
};

use crate::live::{Live, LiveServer};
use crate::metrics::Metrics;
use crate::plugin::{Plugin, SimulationBuilder};
use crate::run_info::{OutputDirectory, RunOutcome, SceneResource};
use crate::scene::{Scene, vector};
use crate::schedule::Stage;
use crate::scour_outputs::Scour;
use scour_systems::clock::StepClock;
use scour_systems::particles::ParticleBuffers;
use scour_systems::scour::BedProfile;

mod writer;
pub(crate) use writer::flatten_scene;
use writer::open;

/// Coordinate frame of every message (the layout's too).
pub use crate::foxglove_layout::FRAME_ID;

/// Bytes per point of `/particles`: four float32 and two uint8.
pub const POINT_STRIDE: usize = 18;

enum Record {
    Particles {
        time_ns: u64,
        count: usize,
        data: Vec<u8>,
    },
    Metrics {
        time_ns: u64,
        json: String,
    },
    Bed {
        time_ns: u64,
        current: Vec<Point3>,
        initial: Vec<Point3>,
    },
    Finish {
        metadata: BTreeMap<String, String>,
    },
    /// Close the chunk, flush, and say so.
    Flush(SyncSender<()>),
}

/// How far the recording has got: run state, saved by checkpoints.
#[derive(Resource, Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RecordingProgress {
    /// Output frames recorded.
    pub frames: u64,
    /// Messages in the file, in file order (the walls' message included; 0 before
    /// the file is opened).
    pub messages: u64,
    /// Message counts after which the writer closed a chunk for a checkpoint.
    pub flush_points: Vec<u64>,
}

/// The messages that a resumed recording copies from the previous file.
struct Replay {
    /// The previous file (renamed aside), deleted once copied.
    source: PathBuf,
    /// Its bytes, read once when the resume checked them.
    bytes: Vec<u8>,
    /// Messages to copy (the walls' message included).
    messages: u64,
    /// Where to close chunks.
    flush_points: Vec<u64>,
}

/// The recorder's end of the channel and the writer thread.
#[derive(Resource)]
pub struct Recorder {
    state: Mutex<RecorderState>,
    particles_every: u64,
    replay: Mutex<Option<Replay>>,
}

enum RecorderState {
    /// Not opened yet (no output directory seen).
    Idle,
    Open {
        sender: SyncSender<Record>,
        writer: JoinHandle<Result<(), String>>,
    },
    Closed,
}

/// `recorder`: writes `DIR/recording.mcap`.
pub struct RecorderEffect;

impl Plugin for RecorderEffect {
    fn effect(&self) -> &'static str {
        "recorder"
    }
    fn summary(&self) -> &'static str {
        "MCAP recording for Foxglove: particles, walls, metrics, scene"
    }
    fn check(&self, scene: &crate::plugin::SceneContext) -> Result<(), String> {
        let ratio =
            scene.scene.output.recording.particles_interval_s / scene.scene.output.interval_s;
        if !(ratio.is_finite() && ratio >= 1.0 - 1e-9 && (ratio - ratio.round()).abs() < 1e-6) {
            return Err(format!(
                "output.recording.particles_interval_s = {} s must be a whole multiple of output.interval_s = {} s",
                scene.scene.output.recording.particles_interval_s, scene.scene.output.interval_s
            ));
        }
        Ok(())
    }
    fn build(&self, builder: &mut SimulationBuilder) {
        let output = &builder.scene.output;
        let particles_every =
            (output.recording.particles_interval_s / output.interval_s).round() as u64;
        builder.world.insert_resource(Recorder {
            state: Mutex::new(RecorderState::Idle),
            particles_every,
            replay: Mutex::new(None),
        });
        builder.world.insert_resource(RecordingProgress::default());
        builder.checkpoint::<RecordingProgress>();
        builder.add_systems(Stage::Record, record_frame);
        builder.add_finish_systems(finish_recording);
    }
}

/// System, record stage: sends this output's metrics row, and the particles when due.
#[allow(
    clippy::too_many_arguments,
    reason = "a system's parameters are its data access"
)]
pub fn record_frame(
    recorder: Res<Recorder>,
    directory: Option<Res<OutputDirectory>>,
    particles: Res<ParticleBuffers>,
    metrics: Res<Metrics>,
    clock: Res<StepClock>,
    scene: Res<SceneResource>,
    scour: Option<Res<Scour>>,
    live: Option<Res<Live>>,
    mut progress: ResMut<RecordingProgress>,
) {
    let Some(directory) = directory else { return };
    let mut state = recorder.state.lock().expect("recorder lock");
    if matches!(*state, RecorderState::Idle) {
        let replay = recorder.replay.lock().expect("recorder lock").take();
        let layout = directory.0.join("foxglove_layout.json");
        if let Err(e) = std::fs::write(&layout, crate::foxglove_layout::layout_text(&scene.scene)) {
            eprintln!("warning: cannot write {}: {e}", layout.display());
        }
        *state = open(
            directory.0.join("recording.mcap"),
            &scene,
            &metrics,
            scour.is_some(),
            replay,
            live.map(|live| live.0.clone()),
        );
        // The walls' message.
        progress.messages = progress.messages.max(1);
    }
    let RecorderState::Open { sender, .. } = &*state else {
        return;
    };
    let time_ns = time_ns(clock.time_s);
    if progress.frames.is_multiple_of(recorder.particles_every) {
        let _ = sender.send(Record::Particles {
            time_ns,
            count: particles.len(),
            data: pack_particles(&particles),
        });
        progress.messages += 1;
    }
    let _ = sender.send(Record::Metrics {
        time_ns,
        json: metrics_json(&metrics),
    });
    progress.messages += 1;
    if let Some(scour) = scour
        && let (Some(current), Some(initial)) = (&scour.current, &scour.initial)
    {
        let line = |profile: &BedProfile| -> Vec<Point3> {
            profile
                .centres()
                .zip(&profile.surface)
                .map(|(x, &y)| Point3 { x, y, z: 0.0 })
                .collect()
        };
        let _ = sender.send(Record::Bed {
            time_ns,
            current: line(current),
            initial: line(initial),
        });
        // `/bed` and `/bed_profile`.
        progress.messages += 2;
    }
    progress.frames += 1;
}

/// Before a checkpoint: has the writer close its chunk and flush every message sent
/// so far, and waits for it. Does nothing without an open recording.
pub fn flush_for_checkpoint(world: &mut World) {
    let Some(recorder) = world.get_resource::<Recorder>() else {
        return;
    };
    let state = recorder.state.lock().expect("recorder lock");
    let RecorderState::Open { sender, .. } = &*state else {
        return;
    };
    let (done, flushed) = sync_channel(1);
    if sender.send(Record::Flush(done)).is_ok() && flushed.recv().is_ok() {
        drop(state);
        let mut progress = world.resource_mut::<RecordingProgress>();
        let messages = progress.messages;
        progress.flush_points.push(messages);
    }
}

/// On resume: moves the previous recording aside (`recording.mcap.resumed`) for the
/// new file to copy its messages up to the checkpoint, after checking that it holds
/// them all. An earlier resume that was itself interrupted left the file aside
/// already; it is used again.
pub fn prepare_resume(world: &mut World, directory: &std::path::Path) -> anyhow::Result<()> {
    let Some(recorder) = world.get_resource::<Recorder>() else {
        return Ok(());
    };
    let progress = world.resource::<RecordingProgress>().clone();
    if progress.messages == 0 {
        return Ok(());
    }
    let path = directory.join("recording.mcap");
    let source = directory.join("recording.mcap.resumed");
    if !source.exists() {
        std::fs::rename(&path, &source).map_err(|e| {
            anyhow::anyhow!(
                "cannot move {} aside to resume the recording: {e}",
                path.display()
            )
        })?;
    }
    let bytes = std::fs::read(&source)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", source.display()))?;
    let available =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| anyhow::anyhow!("the previous recording is not an MCAP file: {e}"))?
            .take_while(Result::is_ok)
            .take(progress.messages as usize)
            .count() as u64;
    if available < progress.messages {
        anyhow::bail!(
            "{} holds {available} complete messages, fewer than the {} recorded before the checkpoint",
            source.display(),
            progress.messages
        );
    }
    *recorder.replay.lock().expect("recorder lock") = Some(Replay {
        source,
        bytes,
        messages: progress.messages,
        flush_points: progress.flush_points,
    });
    Ok(())
}

/// System, finish schedule: writes the run's end and finishes the file.
pub fn finish_recording(recorder: Res<Recorder>, outcome: Res<RunOutcome>) {
    let mut state = recorder.state.lock().expect("recorder lock");
    if let RecorderState::Open { sender, writer } =
        std::mem::replace(&mut *state, RecorderState::Closed)
    {
        let mut metadata = BTreeMap::new();
        metadata.insert("status".to_owned(), outcome.status.clone());
        metadata.insert("steps".to_owned(), outcome.steps.to_string());
        metadata.insert("simulated_time_s".to_owned(), outcome.time_s.to_string());
        if let Some(d) = &outcome.diagnosis {
            metadata.insert("diagnosis".to_owned(), d.clone());
        }
        let _ = sender.send(Record::Finish { metadata });
        drop(sender);
        match writer.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => eprintln!("warning: recording: {e}"),
            Err(_) => eprintln!("warning: recording: the writer thread panicked"),
        }
    }
}

/// Packs every particle as `x, y, speed, pressure` (f32) and `phase, bed_bound` (u8).
pub fn pack_particles(p: &ParticleBuffers) -> Vec<u8> {
    let mut data = Vec::with_capacity(p.len() * POINT_STRIDE);
    for i in 0..p.len() {
        let x = p.position[i];
        for value in [x.x, x.y, p.velocity[i].length(), p.pressure[i]] {
            data.extend_from_slice(&(value as f32).to_le_bytes());
        }
        data.push(p.phase[i] as u8);
        data.push(p.bed_bound[i] as u8);
    }
    data
}

fn metrics_json(metrics: &Metrics) -> String {
    // A value that JSON cannot hold (NaN, infinite) is left out: the schema's one type
    // per field has no room for `null`.
    let row: serde_json::Map<String, serde_json::Value> = metrics
        .columns()
        .iter()
        .zip(metrics.values())
        .filter_map(|(c, v)| serde_json::Number::from_f64(*v).map(|n| (c.clone(), n.into())))
        .collect();
    serde_json::Value::Object(row).to_string()
}

/// Simulated time in ns, the stamp of every message (the live ones too).
pub fn time_ns(time_s: f64) -> u64 {
    (time_s * 1e9).round() as u64
}

fn timestamp(time_ns: u64) -> Timestamp {
    Timestamp::new(
        (time_ns / 1_000_000_000) as u32,
        (time_ns % 1_000_000_000) as u32,
    )
}

fn identity_pose() -> Pose {
    Pose {
        position: Some(Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}
