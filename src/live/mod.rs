//! The live connection (`scour run … --live [ADDR]`): a Foxglove WebSocket server
//! (subprotocol `foxglove.websocket.v1`, [`protocol`]) that serves a running
//! simulation to Foxglove and its open-source fork.
//!
//! It serves the recorder's channels with the same schemas and the same message
//! bytes, stamped with simulated time (the recorder's writer thread hands each new
//! message to [`LiveServer::publish`] after writing it to the file), and a `/status`
//! channel of its own: simulated time, steps per second, ETA and, at the end, how the
//! run ended. The scene's resolved parameters are readable through the protocol's
//! parameter capability; nothing a client sends changes the run (a request the server
//! does not serve gets an error status). The last message of every channel is kept
//! and sent to a client that subscribes later: the walls, published once at t = 0,
//! reach a viewer that connects at any time.
//!
//! **The run never waits for a client.** Each client has its own thread and a
//! bounded queue; [`LiveServer::publish`] only tries to enqueue, and a message that
//! finds the queue of a slow or stalled client full is dropped for that client and
//! counted ([`LiveServer::dropped`], `live_frames_dropped` in `summary.json`). The
//! client's thread stops taking from its queue while the socket does not accept its
//! writes, so a stalled reader fills the queue instead of the memory. What the run
//! pays is a copy of each message and a lock per client.
//!
//! Why a server of our own on `tungstenite` and not the `foxglove` crate's
//! `WebSocketServer`: that one drops the oldest messages of a slow client's queue
//! silently (its count stays inside the crate), and the run must report what its
//! viewers lost. The messages are those of the spec; [`protocol`] writes and parses
//! them.
//!
//! | file | what it holds |
//! |---|---|
//! | `mod.rs` | [`LiveServer`]: binding, channels, publishing, the end of the run |
//! | `protocol.rs` | the protocol's messages, to and from text and bytes |
//! | `client.rs` | one connection: handshake, requests, the paced writes |

mod client;
pub mod protocol;

use std::collections::BTreeMap;
use std::net::{SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use bevy_ecs::resource::Resource;

pub use protocol::ChannelSpec;

/// The default address of `--live`: loopback only.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";

/// Messages a client's queue holds before the next one is dropped for it.
const CLIENT_QUEUE: usize = 128;

/// How long the end of the run waits for the clients to take their last messages.
const FINISH_GRACE: Duration = Duration::from_secs(2);

/// The topic of the server's own status channel.
pub const STATUS_TOPIC: &str = "/status";

/// Its channel id: the first the server adds.
const STATUS_CHANNEL: u32 = 1;

/// One message of `/status` (JSON), at every output and at the end.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StatusMessage {
    /// `running`, then `completed`, `unstable` or `interrupted`.
    pub state: String,
    /// Simulated time (s).
    pub simulated_time_s: f64,
    /// The run's end time (s).
    pub end_time_s: f64,
    /// Steps so far.
    pub steps: u64,
    /// Steps per wall-clock second in this invocation.
    pub steps_per_second: f64,
    /// Estimated wall time to the end (s); absent before it can be estimated.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eta_s: Option<f64>,
    /// Why the run stopped early (`unstable`, `interrupted`); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<String>,
}

impl StatusMessage {
    /// The JSON schema of `/status`: one type per field, as a viewer parses it.
    pub fn json_schema() -> String {
        let number = serde_json::json!({ "type": "number" });
        let string = serde_json::json!({ "type": "string" });
        serde_json::json!({
            "type": "object",
            "properties": {
                "state": string,
                "simulated_time_s": number,
                "end_time_s": number,
                "steps": { "type": "integer" },
                "steps_per_second": number,
                "eta_s": number,
                "diagnosis": string,
            },
        })
        .to_string()
    }
}

/// A channel's message at a simulated time (ns), on its way to one client.
#[derive(Clone)]
struct Outbound {
    channel: u32,
    time_ns: u64,
    payload: Arc<[u8]>,
}

/// A connected client, as the publishers see it.
struct ClientHandle {
    queue: SyncSender<Outbound>,
    /// Its subscriptions: channel id → subscription id.
    subscriptions: Arc<Mutex<BTreeMap<u32, u32>>>,
    alive: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

/// A channel's last message: its simulated time (ns) and payload.
type Latched = (u64, Arc<[u8]>);

/// What the server and its client threads share.
struct Shared {
    name: String,
    session_id: String,
    metadata: BTreeMap<String, String>,
    parameters: BTreeMap<String, String>,
    channels: Mutex<Vec<ChannelSpec>>,
    /// The last message of each channel.
    latched: Mutex<BTreeMap<u32, Latched>>,
    clients: Mutex<Vec<ClientHandle>>,
    dropped: AtomicU64,
    /// Clients that have subscribed to a channel of the recording (not only to
    /// `/status`).
    subscribers: AtomicU64,
    /// The run has ended: clients send what they hold, the final status, and close.
    shutdown: AtomicBool,
    /// The final `status` op message (text), once the run has ended.
    farewell: Mutex<Option<String>>,
}

impl Shared {
    fn channels(&self) -> Vec<ChannelSpec> {
        self.channels.lock().expect("live lock").clone()
    }

    fn latched(&self, channel: u32) -> Option<Latched> {
        self.latched
            .lock()
            .expect("live lock")
            .get(&channel)
            .cloned()
    }
}

/// The live server of one run.
pub struct LiveServer {
    address: SocketAddr,
    shared: Arc<Shared>,
    acceptor: Mutex<Option<JoinHandle<()>>>,
}

/// The run's live server, for the recorder and the run loop.
#[derive(Resource, Clone)]
pub struct Live(pub Arc<LiveServer>);

impl LiveServer {
    /// Binds `address` (`HOST:PORT`; port 0 picks a free one) and starts accepting
    /// clients. `name` and `metadata` go into `serverInfo`, `parameters` are what
    /// clients can read. An address that cannot be bound is an error that says so,
    /// before anything of the run is touched.
    pub fn bind(
        address: &str,
        name: &str,
        metadata: BTreeMap<String, String>,
        parameters: BTreeMap<String, String>,
    ) -> anyhow::Result<Arc<Self>> {
        let listener = TcpListener::bind(address).map_err(|e| {
            let why = if e.kind() == std::io::ErrorKind::AddrInUse {
                "the address is in use (another `scour run --live`, or a Foxglove bridge?); give another one with --live HOST:PORT".to_owned()
            } else {
                e.to_string()
            };
            anyhow::anyhow!("--live: cannot serve on {address}: {why}")
        })?;
        let bound = listener.local_addr()?;
        listener
            .set_nonblocking(true)
            .context("--live: cannot make the listener non-blocking")?;
        let session_id = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
            .to_string();
        let shared = Arc::new(Shared {
            name: name.to_owned(),
            session_id,
            metadata,
            parameters,
            channels: Mutex::new(Vec::new()),
            latched: Mutex::new(BTreeMap::new()),
            clients: Mutex::new(Vec::new()),
            dropped: AtomicU64::new(0),
            subscribers: AtomicU64::new(0),
            shutdown: AtomicBool::new(false),
            farewell: Mutex::new(None),
        });
        let server = Self {
            address: bound,
            shared: shared.clone(),
            acceptor: Mutex::new(None),
        };
        let status_channel = server.add_channel(
            STATUS_TOPIC,
            "json",
            "scour.Status",
            "jsonschema",
            StatusMessage::json_schema().into_bytes(),
        );
        let acceptor = std::thread::Builder::new()
            .name("scour-live".into())
            .spawn(move || accept(listener, shared))
            .context("--live: cannot start the server thread")?;
        *server.acceptor.lock().expect("live lock") = Some(acceptor);
        debug_assert_eq!(status_channel, STATUS_CHANNEL);
        Ok(Arc::new(server))
    }

    /// The address it listens on.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Advertises a channel (to the clients connected now and to every later one)
    /// and returns its id.
    pub fn add_channel(
        &self,
        topic: &str,
        encoding: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema: Vec<u8>,
    ) -> u32 {
        let mut channels = self.shared.channels.lock().expect("live lock");
        let id = channels.len() as u32 + 1;
        channels.push(ChannelSpec {
            id,
            topic: topic.to_owned(),
            encoding: encoding.to_owned(),
            schema_name: schema_name.to_owned(),
            schema_encoding: schema_encoding.to_owned(),
            schema,
        });
        id
    }

    /// Offers `payload` on `channel` at simulated time `time_ns` to every client
    /// subscribed to it; never waits. A full client queue drops the message for that
    /// client ([`Self::dropped`]).
    pub fn publish(&self, channel: u32, time_ns: u64, payload: &[u8]) {
        let payload: Arc<[u8]> = Arc::from(payload);
        self.shared
            .latched
            .lock()
            .expect("live lock")
            .insert(channel, (time_ns, payload.clone()));
        let mut clients = self.shared.clients.lock().expect("live lock");
        clients.retain(|c| c.alive.load(Ordering::Acquire));
        for client in clients.iter() {
            if !client
                .subscriptions
                .lock()
                .expect("live lock")
                .contains_key(&channel)
            {
                continue;
            }
            let message = Outbound {
                channel,
                time_ns,
                payload: payload.clone(),
            };
            match client.queue.try_send(message) {
                Ok(()) | Err(TrySendError::Disconnected(_)) => {}
                Err(TrySendError::Full(_)) => {
                    self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Publishes a `/status` message.
    pub fn publish_status(&self, time_ns: u64, status: &StatusMessage) {
        let text = serde_json::to_string(status).expect("a status serialises");
        self.publish(STATUS_CHANNEL, time_ns, text.as_bytes());
    }

    /// The run's `/status` while it goes: `steps_this_invocation` steps and the
    /// simulated time from `start_time_s` to `time_s` in `elapsed_s` of wall time
    /// give the rate and the ETA.
    pub fn running_status(
        time_s: f64,
        start_time_s: f64,
        end_s: f64,
        steps: u64,
        steps_this_invocation: u64,
        elapsed_s: f64,
    ) -> StatusMessage {
        let elapsed = elapsed_s.max(1e-9);
        let done = time_s - start_time_s;
        let eta_s = (done > 0.0).then(|| elapsed * (end_s - time_s).max(0.0) / done);
        StatusMessage {
            state: "running".into(),
            simulated_time_s: time_s,
            end_time_s: end_s,
            steps,
            steps_per_second: steps_this_invocation as f64 / elapsed,
            eta_s,
            diagnosis: None,
        }
    }

    /// Whether the recording's channels are advertised (the recorder has opened its
    /// file), beside `/status`.
    pub fn serves_the_recording(&self) -> bool {
        self.shared.channels.lock().expect("live lock").len() > 1
    }

    /// Waits up to `timeout` for a client to subscribe to a channel of the
    /// recording; whether one did.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while self.shared.subscribers.load(Ordering::Acquire) == 0 {
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        true
    }

    /// Messages dropped for slow clients so far.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// The end of the run: publishes the final `/status`, has every client send what
    /// its queue holds and a `status` message with the end (an error where the run
    /// did not complete), closes the connections, and stops. Waits at most
    /// two seconds (`FINISH_GRACE`) for the clients: a stalled one is cut off.
    pub fn finish(&self, time_ns: u64, status: &StatusMessage) {
        self.publish_status(time_ns, status);
        let level = if status.state == "completed" {
            protocol::Level::Info
        } else {
            protocol::Level::Error
        };
        let mut message = format!(
            "run {} at t = {} s after {} steps",
            status.state, status.simulated_time_s, status.steps
        );
        if let Some(why) = &status.diagnosis {
            message += &format!(": {why}");
        }
        *self.shared.farewell.lock().expect("live lock") =
            Some(protocol::status(level, &message, Some("run")));
        self.shared.shutdown.store(true, Ordering::Release);
        if let Some(acceptor) = self.acceptor.lock().expect("live lock").take() {
            let _ = acceptor.join();
        }
        let clients = std::mem::take(&mut *self.shared.clients.lock().expect("live lock"));
        let deadline = Instant::now() + FINISH_GRACE;
        for client in clients {
            while !client.thread.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if client.thread.is_finished() {
                let _ = client.thread.join();
            }
        }
    }
}

/// The acceptor thread: a client thread per connection, until the run ends.
fn accept(listener: TcpListener, shared: Arc<Shared>) {
    while !shared.shutdown.load(Ordering::Acquire) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let (queue, receiver) = sync_channel(CLIENT_QUEUE);
                let subscriptions = Arc::new(Mutex::new(BTreeMap::new()));
                let alive = Arc::new(AtomicBool::new(true));
                let connection = client::Connection {
                    shared: shared.clone(),
                    receiver,
                    subscriptions: subscriptions.clone(),
                    alive: alive.clone(),
                };
                let spawned = std::thread::Builder::new()
                    .name(format!("scour-live-{peer}"))
                    .spawn(move || connection.serve(stream));
                if let Ok(thread) = spawned {
                    shared
                        .clients
                        .lock()
                        .expect("live lock")
                        .push(ClientHandle {
                            queue,
                            subscriptions,
                            alive,
                            thread,
                        });
                }
            }
            // None waiting (the listener does not block), or a connection that
            // failed before it was accepted.
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}
