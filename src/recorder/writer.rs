//! The recorder's writer thread: it opens `recording.mcap`, plans and advertises its
//! channels, encodes each record as it arrives, writes zstd chunks, replays a resumed
//! run's messages, and finishes the file with its summary in a canonical order.

use super::*;

pub(super) fn open(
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
