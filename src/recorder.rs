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

fn open(
    path: PathBuf,
    scene: &SceneResource,
    metrics: &Metrics,
    bed: bool,
    replay: Option<Replay>,
    live: Option<std::sync::Arc<LiveServer>>,
) -> RecorderState {
    // Readable too: the summary is put in canonical order once the file is finished.
    let file = match File::options()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(&path)
    {
        Ok(f) => f,
        Err(e) => {
            eprintln!(
                "warning: cannot create {}: {e}; recording off",
                path.display()
            );
            return RecorderState::Closed;
        }
    };
    // Bounded: a slow disk slows the run instead of filling memory.
    let (sender, receiver) = sync_channel(64);
    let scene = scene.clone();
    let plan = channel_plan(metrics.columns(), bed);
    // Advertised here, not by the writer thread: once the recorder is open, a
    // client (and `--live-wait`) sees the recording's channels.
    let outlet = Outlet::advertise(live, &plan);
    let writer = std::thread::Builder::new()
        .name("scour-recorder".into())
        .spawn(move || {
            write_recording(file, &scene, &plan, outlet, replay, receiver)
                .map_err(|e| e.to_string())
        })
        .expect("spawn the recorder thread");
    RecorderState::Open { sender, writer }
}

fn encode(message: &impl Encode) -> Vec<u8> {
    let mut buffer = Vec::with_capacity(message.encoded_len().unwrap_or(1024));
    message.encode(&mut buffer).expect("a Vec grows as needed");
    buffer
}

/// A schema as the file and the live server store it.
struct Schema {
    name: String,
    encoding: &'static str,
    data: Vec<u8>,
}

impl Schema {
    fn json(name: &str, schema: String) -> Self {
        Self {
            name: name.into(),
            encoding: "jsonschema",
            data: schema.into_bytes(),
        }
    }
}

/// A Foxglove message type's schema (a protobuf `FileDescriptorSet`).
fn foxglove_schema<T: Encode>() -> Schema {
    let schema = T::get_schema().expect("foxglove schemas are known");
    debug_assert_eq!(schema.encoding, "protobuf");
    Schema {
        name: schema.name,
        encoding: "protobuf",
        data: schema.data.into_owned(),
    }
}

/// A channel of the recording: topic, message encoding, schema.
struct PlannedChannel {
    topic: &'static str,
    encoding: &'static str,
    schema: Schema,
}

/// The recording's channels, in the file's order: the particles, the walls, with a
/// bed the bed surface, the metrics (`columns`), with a bed the bed profile.
fn channel_plan(columns: &[String], bed: bool) -> Vec<PlannedChannel> {
    let channel = |topic, encoding, schema| PlannedChannel {
        topic,
        encoding,
        schema,
    };
    let properties: serde_json::Map<String, serde_json::Value> = columns
        .iter()
        .map(|c| (c.clone(), serde_json::json!({ "type": "number" })))
        .collect();
    let metrics = serde_json::json!({ "type": "object", "properties": properties }).to_string();
    let numbers = serde_json::json!({ "type": "array", "items": { "type": "number" } });
    let profile = serde_json::json!({
        "type": "object",
        "properties": { "x_m": numbers, "bed_y_m": numbers, "initial_bed_y_m": numbers },
    })
    .to_string();
    let mut plan = vec![
        channel("/particles", "protobuf", foxglove_schema::<PointCloud>()),
        channel("/geometry", "protobuf", foxglove_schema::<SceneUpdate>()),
    ];
    if bed {
        plan.push(channel(
            "/bed",
            "protobuf",
            foxglove_schema::<SceneUpdate>(),
        ));
    }
    plan.push(channel(
        "/metrics",
        "json",
        Schema::json("scour.Metrics", metrics),
    ));
    if bed {
        plan.push(channel(
            "/bed_profile",
            "json",
            Schema::json("scour.BedProfile", profile),
        ));
    }
    plan
}

/// The file's channels as the live server knows them (none without `--live`).
struct Outlet {
    live: Option<std::sync::Arc<LiveServer>>,
    /// The live id of each planned channel.
    planned: Vec<u32>,
    /// File channel id → live channel id.
    ids: BTreeMap<u16, u32>,
}

impl Outlet {
    /// Advertises the planned channels on the live server.
    fn advertise(live: Option<std::sync::Arc<LiveServer>>, plan: &[PlannedChannel]) -> Self {
        let planned = live.as_ref().map_or_else(Vec::new, |live| {
            plan.iter()
                .map(|c| {
                    live.add_channel(
                        c.topic,
                        c.encoding,
                        &c.schema.name,
                        c.schema.encoding,
                        c.schema.data.clone(),
                    )
                })
                .collect()
        });
        Self {
            live,
            planned,
            ids: BTreeMap::new(),
        }
    }

    /// The planned channel `k` has the file's id `id`.
    fn file_channel(&mut self, k: usize, id: u16) {
        if let Some(&live_id) = self.planned.get(k) {
            self.ids.insert(id, live_id);
        }
    }

    /// Hands a message just written to the file to the live server.
    fn publish(&self, channel: u16, time_ns: u64, data: &[u8]) {
        if let (Some(live), Some(&id)) = (&self.live, self.ids.get(&channel)) {
            live.publish(id, time_ns, data);
        }
    }
}

/// The writer thread: header records, then one message per record until `Finish`.
fn write_recording(
    file: File,
    scene: &SceneResource,
    plan: &[PlannedChannel],
    mut outlet: Outlet,
    replay: Option<Replay>,
    receiver: Receiver<Record>,
) -> mcap::McapResult<()> {
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(1 << 20))
        .profile("")
        .library(format!("scour {}", env!("CARGO_PKG_VERSION")));
    let mut writer = options.create(BufWriter::new(file))?;
    // The scene and the parameters first, before any chunk: an attachment or a
    // metadata record closes the open chunk, and one closed holding only schemas and
    // channels has no message index, which the viewers' indexed reader refuses
    // ("Chunks without message indexes are not currently supported"), dropping the
    // playback from the first second.
    writer.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: scene.file_name.clone(),
        media_type: "text/plain".into(),
        data: std::borrow::Cow::Borrowed(scene.text.as_bytes()),
    })?;
    writer.write_metadata(&mcap::records::Metadata {
        name: "parameters".into(),
        metadata: flatten_scene(&scene.scene),
    })?;

    let mut ids = BTreeMap::new();
    for (k, channel) in plan.iter().enumerate() {
        let schema = &channel.schema;
        let schema_id = writer.add_schema(&schema.name, schema.encoding, &schema.data)?;
        let id =
            writer.add_channel(schema_id, channel.topic, channel.encoding, &BTreeMap::new())?;
        outlet.file_channel(k, id);
        ids.insert(channel.topic, id);
    }
    let particles = ids["/particles"];
    let geometry = ids["/geometry"];
    let metrics = ids["/metrics"];
    let bed_channel = ids.get("/bed").copied();
    let profile_channel = ids.get("/bed_profile").copied();

    let walls = SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(0)),
            frame_id: FRAME_ID.into(),
            id: "walls".into(),
            lines: scene
                .scene
                .all_walls()
                .iter()
                .map(|w| LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    pose: Some(identity_pose()),
                    thickness: 2.0,
                    scale_invariant: true,
                    points: w
                        .points
                        .iter()
                        .map(|&p| {
                            let v = vector(p);
                            Point3 {
                                x: v.x,
                                y: v.y,
                                z: 0.0,
                            }
                        })
                        .collect(),
                    color: Some(Color {
                        r: 0.6,
                        g: 0.6,
                        b: 0.6,
                        a: 1.0,
                    }),
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        }],
    };
    // One sequence per channel (there are at most six).
    let mut sequence = [0u32; 8];
    let mut write =
        |writer: &mut mcap::Writer<BufWriter<File>>, channel: u16, time_ns: u64, data: &[u8]| {
            let k = channel as usize % sequence.len();
            sequence[k] += 1;
            writer.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: sequence[k],
                    log_time: time_ns,
                    publish_time: time_ns,
                },
                data,
            )
        };
    let walls = encode(&walls);
    write(&mut writer, geometry, 0, &walls)?;
    outlet.publish(geometry, 0, &walls);
    if let Some(replay) = replay {
        // Same header records, same channel ids: copy the messages after the walls'.
        let messages = mcap::MessageStream::new_with_options(
            &replay.bytes,
            mcap::read::Options::IgnoreEndMagic.into(),
        )?;
        for (k, message) in messages.enumerate().take(replay.messages as usize).skip(1) {
            let message = message?;
            write(
                &mut writer,
                message.channel.id,
                message.log_time,
                &message.data,
            )?;
            if replay.flush_points.contains(&(k as u64 + 1)) {
                writer.flush()?;
            }
        }
        std::fs::remove_file(&replay.source)?;
    }

    let fields = [
        ("x", 0, NumericType::Float32),
        ("y", 4, NumericType::Float32),
        ("speed", 8, NumericType::Float32),
        ("pressure", 12, NumericType::Float32),
        ("phase", 16, NumericType::Uint8),
        ("bed_bound", 17, NumericType::Uint8),
    ]
    .map(|(name, offset, kind)| PackedElementField {
        name: name.into(),
        offset,
        r#type: kind as i32,
    })
    .to_vec();
    for record in receiver {
        match record {
            Record::Particles {
                time_ns,
                count,
                data,
            } => {
                debug_assert_eq!(data.len(), count * POINT_STRIDE);
                let cloud = PointCloud {
                    timestamp: Some(timestamp(time_ns)),
                    frame_id: FRAME_ID.into(),
                    pose: Some(identity_pose()),
                    point_stride: POINT_STRIDE as u32,
                    fields: fields.clone(),
                    data: data.into(),
                };
                let cloud = encode(&cloud);
                write(&mut writer, particles, time_ns, &cloud)?;
                outlet.publish(particles, time_ns, &cloud);
            }
            Record::Metrics { time_ns, json } => {
                write(&mut writer, metrics, time_ns, json.as_bytes())?;
                outlet.publish(metrics, time_ns, json.as_bytes());
            }
            Record::Bed {
                time_ns,
                current,
                initial,
            } => {
                let Some(channel) = bed_channel else { continue };
                if let Some(profile) = profile_channel {
                    let numbers = |points: &[Point3], f: fn(&Point3) -> f64| -> Vec<f64> {
                        points.iter().map(f).collect()
                    };
                    let json = serde_json::json!({
                        "x_m": numbers(&current, |p| p.x),
                        "bed_y_m": numbers(&current, |p| p.y),
                        "initial_bed_y_m": numbers(&initial, |p| p.y),
                    })
                    .to_string();
                    write(&mut writer, profile, time_ns, json.as_bytes())?;
                    outlet.publish(profile, time_ns, json.as_bytes());
                }
                let strip = |points: Vec<Point3>, color: Color| LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    pose: Some(identity_pose()),
                    thickness: 3.0,
                    scale_invariant: true,
                    points,
                    color: Some(color),
                    ..Default::default()
                };
                let update = SceneUpdate {
                    deletions: Vec::new(),
                    entities: vec![SceneEntity {
                        timestamp: Some(timestamp(time_ns)),
                        frame_id: FRAME_ID.into(),
                        id: "bed".into(),
                        lines: vec![
                            strip(
                                current,
                                Color {
                                    r: 0.85,
                                    g: 0.65,
                                    b: 0.3,
                                    a: 1.0,
                                },
                            ),
                            strip(
                                initial,
                                Color {
                                    r: 0.5,
                                    g: 0.5,
                                    b: 0.9,
                                    a: 0.8,
                                },
                            ),
                        ],
                        ..Default::default()
                    }],
                };
                let update = encode(&update);
                write(&mut writer, channel, time_ns, &update)?;
                outlet.publish(channel, time_ns, &update);
            }
            Record::Flush(done) => {
                writer.flush()?;
                let _ = done.send(());
            }
            Record::Finish { metadata } => {
                writer.write_metadata(&mcap::records::Metadata {
                    name: "run".into(),
                    metadata,
                })?;
                break;
            }
        }
    }
    writer.finish()?;
    let mut file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| mcap::McapError::Io(e.into_error()))?;
    canonical_summary_order(&mut file)?;
    Ok(())
}

/// Puts the schema and channel records of a finished file's summary section in id
/// order and updates the footer's CRC. `mcap` writes them from a `HashMap`, in an
/// order that differs between any two runs; in id order the same run gives the same
/// bytes (a resumed run the same bytes as an uninterrupted one). The groups keep
/// their place and length, so the summary offsets stay valid.
fn canonical_summary_order(file: &mut File) -> std::io::Result<()> {
    use std::io::{Read, Seek, SeekFrom, Write};
    const SCHEMA: u8 = 0x03;
    const CHANNEL: u8 = 0x04;
    const SUMMARY_OFFSET: u8 = 0x0E;
    // Footer: opcode, length (u64), summary_start, summary_offset_start (u64), crc
    // (u32); then the 8-byte magic.
    const FOOTER: u64 = 1 + 8 + 8 + 8 + 4;
    let length = file.seek(SeekFrom::End(0))?;
    let footer_start = length - 8 - FOOTER;
    file.seek(SeekFrom::Start(footer_start))?;
    let mut footer = [0u8; FOOTER as usize];
    file.read_exact(&mut footer)?;
    let u64_at = |b: &[u8], k: usize| u64::from_le_bytes(b[k..k + 8].try_into().expect("8 bytes"));
    let summary_start = u64_at(&footer, 9);
    let offsets_start = u64_at(&footer, 17);
    if summary_start == 0 || offsets_start == 0 {
        return Ok(());
    }
    file.seek(SeekFrom::Start(summary_start))?;
    let mut summary = vec![0u8; (footer_start - summary_start) as usize];
    file.read_exact(&mut summary)?;
    // The records of `bytes`, as (start, end) ranges.
    let records = |bytes: &[u8]| {
        let mut ranges = Vec::new();
        let mut at = 0;
        while at + 9 <= bytes.len() {
            let end = at + 9 + u64_at(bytes, at + 1) as usize;
            ranges.push((at, end.min(bytes.len())));
            at = end;
        }
        ranges
    };
    let offsets = (offsets_start - summary_start) as usize;
    let groups: Vec<(u8, usize, usize)> = records(&summary[offsets..])
        .into_iter()
        .map(|(s, _)| &summary[offsets + s..])
        .filter(|r| r[0] == SUMMARY_OFFSET)
        .map(|r| {
            let start = (u64_at(r, 10) - summary_start) as usize;
            (r[9], start, start + u64_at(r, 18) as usize)
        })
        .collect();
    for (opcode, start, end) in groups {
        if !matches!(opcode, SCHEMA | CHANNEL) || end > offsets {
            continue;
        }
        let group = summary[start..end].to_vec();
        let mut ranges = records(&group);
        // Both records begin with their u16 id.
        ranges.sort_by_key(|&(s, _)| u16::from_le_bytes([group[s + 9], group[s + 10]]));
        let sorted: Vec<u8> = ranges
            .iter()
            .flat_map(|&(s, e)| group[s..e].iter().copied())
            .collect();
        summary[start..end].copy_from_slice(&sorted);
    }
    let mut crc = crc32fast::Hasher::new();
    crc.update(&summary);
    crc.update(&footer[..25]);
    footer[25..29].copy_from_slice(&crc.finalize().to_le_bytes());
    file.seek(SeekFrom::Start(summary_start))?;
    file.write_all(&summary)?;
    file.write_all(&footer)?;
    file.sync_all()
}

/// The scene as `path = value` pairs (the paths `--set` accepts).
pub(crate) fn flatten_scene(scene: &Scene) -> BTreeMap<String, String> {
    fn walk(prefix: &str, value: &serde_json::Value, out: &mut BTreeMap<String, String>) {
        match value {
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    walk(
                        &if prefix.is_empty() {
                            k.clone()
                        } else {
                            format!("{prefix}.{k}")
                        },
                        v,
                        out,
                    );
                }
            }
            serde_json::Value::Array(items) => {
                for (k, v) in items.iter().enumerate() {
                    walk(&format!("{prefix}.{k}"), v, out);
                }
            }
            other => {
                out.insert(prefix.to_owned(), other.to_string());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(
        "",
        &serde_json::to_value(scene).expect("a scene serialises"),
        &mut out,
    );
    out
}
