//! One client's connection: the handshake (the client must offer
//! `foxglove.websocket.v1`), `serverInfo` and the advertisements, then a loop that
//! answers the client's requests and writes its queue.
//!
//! The socket has short read and write timeouts, so that one thread both listens and
//! writes. A write the socket does not take stays in the WebSocket's buffer, and the
//! thread takes nothing more from the queue until that buffer has gone out: a
//! stalled reader leaves its queue full, where [`super::LiveServer::publish`] counts
//! what it drops, and costs no memory beyond it.

use std::collections::BTreeMap;
use std::io::ErrorKind;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::{HeaderValue, StatusCode};
use tungstenite::{Error, Message, WebSocket};

use super::protocol::{self, ClientRequest, Level};
use super::{FINISH_GRACE, Outbound, STATUS_CHANNEL, Shared};

/// Read and write timeout of the socket: the loop's period when it is idle.
const POLL: Duration = Duration::from_millis(5);

/// Messages written between two looks at the client's requests.
const BURST: usize = 16;

/// A connection's state, moved into its thread.
pub(super) struct Connection {
    pub(super) shared: Arc<Shared>,
    pub(super) receiver: Receiver<Outbound>,
    pub(super) subscriptions: Arc<Mutex<BTreeMap<u32, u32>>>,
    pub(super) alive: Arc<AtomicBool>,
}

/// Whether an I/O error only means "not now".
fn is_not_now(error: &Error) -> bool {
    matches!(error, Error::Io(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted))
}

/// Accepts the request if it offers the subprotocol, and answers with it.
fn negotiate(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
    let offered = request
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == protocol::SUBPROTOCOL);
    if offered {
        response.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            HeaderValue::from_static(protocol::SUBPROTOCOL),
        );
        Ok(response)
    } else {
        let mut refusal = ErrorResponse::new(Some(format!(
            "this is a Foxglove WebSocket server: offer the subprotocol {}",
            protocol::SUBPROTOCOL
        )));
        *refusal.status_mut() = StatusCode::BAD_REQUEST;
        Err(refusal)
    }
}

impl Connection {
    /// Serves the client until it goes or the run has ended.
    pub(super) fn serve(self, stream: TcpStream) {
        let _ = self.session(stream);
        self.alive.store(false, Ordering::Release);
    }

    fn session(&self, stream: TcpStream) -> Result<(), Error> {
        stream.set_nonblocking(false)?;
        stream.set_nodelay(true)?;
        // The handshake is short; a client that sends nothing is dropped.
        stream.set_read_timeout(Some(Duration::from_secs(5)))?;
        stream.set_write_timeout(Some(Duration::from_secs(5)))?;
        let mut socket = tungstenite::accept_hdr(stream, negotiate).map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => e,
            tungstenite::HandshakeError::Interrupted(_) => {
                Error::Io(std::io::Error::from(ErrorKind::TimedOut))
            }
        })?;
        socket.get_mut().set_read_timeout(Some(POLL))?;
        socket.get_mut().set_write_timeout(Some(POLL))?;
        let shared = &*self.shared;
        socket.send(Message::text(protocol::server_info(
            &shared.name,
            &shared.session_id,
            &shared.metadata,
        )))?;
        let mut advertised = 0;
        let mut writer = Writer {
            pending: false,
            last_time_ns: None,
        };
        let mut ending: Option<Instant> = None;
        loop {
            // Channels added since (the recorder's, once its file is open).
            let channels = shared.channels();
            if channels.len() > advertised {
                writer.write(
                    &mut socket,
                    Message::text(protocol::advertise(&channels[advertised..])),
                )?;
                advertised = channels.len();
            }
            match socket.read() {
                Ok(message) => self.answer(&mut socket, &mut writer, message, &channels)?,
                Err(e) if is_not_now(&e) => {}
                Err(e) => return Err(e),
            }
            if writer.pending {
                writer.flush(&mut socket)?;
            }
            let mut empty = false;
            for _ in 0..BURST {
                if writer.pending {
                    break;
                }
                match self.receiver.try_recv() {
                    Ok(outbound) => self.send(&mut socket, &mut writer, outbound)?,
                    Err(TryRecvError::Empty | TryRecvError::Disconnected) => {
                        empty = true;
                        break;
                    }
                }
            }
            if writer.pending {
                writer.flush(&mut socket)?;
            }
            if shared.shutdown.load(Ordering::Acquire) {
                let since = *ending.get_or_insert_with(Instant::now);
                if empty && !writer.pending {
                    let farewell = shared.farewell.lock().expect("live lock").clone();
                    if let Some(text) = farewell {
                        let _ = socket.send(Message::text(text));
                    }
                    let _ = socket.close(None);
                    let _ = socket.flush();
                    return Ok(());
                }
                if since.elapsed() > FINISH_GRACE {
                    return Ok(());
                }
            }
        }
    }

    /// Writes a queued message under the client's subscription, after a `Time`
    /// message where the simulated time has advanced.
    fn send(
        &self,
        socket: &mut WebSocket<TcpStream>,
        writer: &mut Writer,
        outbound: Outbound,
    ) -> Result<(), Error> {
        let Outbound {
            channel,
            time_ns,
            payload,
        } = outbound;
        let Some(subscription) = self
            .subscriptions
            .lock()
            .expect("live lock")
            .get(&channel)
            .copied()
        else {
            return Ok(());
        };
        writer.data(socket, subscription, time_ns, &payload)
    }

    /// Answers one message of the client.
    fn answer(
        &self,
        socket: &mut WebSocket<TcpStream>,
        writer: &mut Writer,
        message: Message,
        channels: &[protocol::ChannelSpec],
    ) -> Result<(), Error> {
        let refuse = |level: Level, why: String| Message::text(protocol::status(level, &why, None));
        let request = match message {
            Message::Text(text) => protocol::parse_client_text(text.as_str()),
            Message::Binary(_) => Err(
                "binary client messages are not served: this server publishes a simulation and takes no client data or service calls"
                    .to_owned(),
            ),
            // Pings are answered by the WebSocket itself; a close is driven by `read`.
            _ => return Ok(()),
        };
        let reply = match request {
            Err(why) => vec![refuse(Level::Error, why)],
            Ok(ClientRequest::Subscribe(pairs)) => {
                let mut replies = Vec::new();
                let mut latched = Vec::new();
                {
                    let mut subscriptions = self.subscriptions.lock().expect("live lock");
                    let before = subscriptions.keys().any(|&c| c != STATUS_CHANNEL);
                    for (subscription, channel) in pairs {
                        if !channels.iter().any(|c| c.id == channel) {
                            replies.push(refuse(
                                Level::Warning,
                                format!("subscribe: channel {channel} is not advertised; subscription {subscription} ignored"),
                            ));
                        } else if subscriptions.values().any(|&s| s == subscription) {
                            replies.push(refuse(
                                Level::Error,
                                format!("subscribe: subscription id {subscription} is in use"),
                            ));
                        } else if let std::collections::btree_map::Entry::Vacant(entry) =
                            subscriptions.entry(channel)
                        {
                            entry.insert(subscription);
                            latched.push((subscription, channel));
                        } else {
                            replies.push(refuse(
                                Level::Warning,
                                format!("subscribe: channel {channel} is already subscribed"),
                            ));
                        }
                    }
                    if !before && subscriptions.keys().any(|&c| c != STATUS_CHANNEL) {
                        self.shared.subscribers.fetch_add(1, Ordering::AcqRel);
                    }
                }
                for message in replies {
                    writer.write(socket, message)?;
                }
                // The channel's last message, so that a late viewer has the walls.
                for (subscription, channel) in latched {
                    if let Some((time_ns, payload)) = self.shared.latched(channel) {
                        writer.data(socket, subscription, time_ns, &payload)?;
                    }
                }
                return Ok(());
            }
            Ok(ClientRequest::Unsubscribe(ids)) => {
                let mut subscriptions = self.subscriptions.lock().expect("live lock");
                let mut replies = Vec::new();
                for id in ids {
                    let before = subscriptions.len();
                    subscriptions.retain(|_, &mut s| s != id);
                    if subscriptions.len() == before {
                        replies.push(refuse(
                            Level::Warning,
                            format!("unsubscribe: no subscription {id}"),
                        ));
                    }
                }
                replies
            }
            Ok(ClientRequest::GetParameters { names, id }) => {
                vec![Message::text(protocol::parameter_values(
                    &self.shared.parameters,
                    &names,
                    id.as_deref(),
                ))]
            }
            Ok(ClientRequest::SetParameters { id }) => {
                let mut replies = vec![refuse(
                    Level::Error,
                    "setParameters: the parameters are read-only; nothing a client sends changes the run".into(),
                )];
                if let Some(id) = id {
                    replies.push(Message::text(protocol::parameter_values(
                        &BTreeMap::new(),
                        &[],
                        Some(&id),
                    )));
                }
                replies
            }
            Ok(ClientRequest::Unsupported(op)) => vec![refuse(
                Level::Error,
                format!(
                    "`{op}` is not served: this server publishes a simulation (capabilities: {})",
                    protocol::CAPABILITIES.join(", ")
                ),
            )],
        };
        for message in reply {
            writer.write(socket, message)?;
        }
        Ok(())
    }
}

/// The writes of one connection: whether a write is still in the buffer, and the
/// last `Time` sent.
struct Writer {
    pending: bool,
    last_time_ns: Option<u64>,
}

impl Writer {
    /// Writes `message`; one the socket does not take now stays in the buffer.
    fn write(&mut self, socket: &mut WebSocket<TcpStream>, message: Message) -> Result<(), Error> {
        match socket.write(message) {
            Ok(()) => self.flush(socket),
            Err(e) if is_not_now(&e) => {
                self.pending = true;
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    fn flush(&mut self, socket: &mut WebSocket<TcpStream>) -> Result<(), Error> {
        match socket.flush() {
            Ok(()) => {
                self.pending = false;
                Ok(())
            }
            Err(e) if is_not_now(&e) => {
                self.pending = true;
                Ok(())
            }
            Err(e) => Err(e),
        }
    }

    /// A `Message Data` frame, after a `Time` frame where the time advanced.
    fn data(
        &mut self,
        socket: &mut WebSocket<TcpStream>,
        subscription: u32,
        time_ns: u64,
        payload: &[u8],
    ) -> Result<(), Error> {
        if self.last_time_ns.is_none_or(|t| time_ns > t) {
            self.write(socket, Message::binary(protocol::time(time_ns)))?;
            self.last_time_ns = Some(time_ns);
        }
        self.write(
            socket,
            Message::binary(protocol::message_data(subscription, time_ns, payload)),
        )
    }
}
