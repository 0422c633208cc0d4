//! A live view: a Foxglove WebSocket server (subprotocol `foxglove.websocket.v1`) with the
//! recording's channels. The server advertises every channel on connect; a client subscribes
//! to the ones it shows and gets their messages as binary frames (opcode 1: subscription id,
//! log time, JSON payload).
//!
//! The encoder never waits for a viewer: each client has a bounded queue of its own, a full
//! one drops the message and counts it ([`LiveCounts::dropped`]), and each client's socket is
//! written by its own thread, which takes no more from its queue while the kernel has not taken
//! the last batch: a viewer that never reads stalls only itself, at most a batch and a small
//! socket buffer behind. At most [`MAX_VIEWERS`] at once; a connection that does not finish its
//! handshake within [`HANDSHAKE`] is closed.

use crate::channels::Layout;
use serde_json::json;
use std::collections::HashMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The subprotocol this server speaks.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Messages a client's queue holds before the next is dropped.
const CLIENT_QUEUE: usize = 256;
/// How long a client's thread waits on its socket before it looks at its queue again.
const POLL: Duration = Duration::from_millis(5);
/// The most one message may be (the advertise of a 10,000-agent run is a few megabytes).
const MAX_MESSAGE: usize = 64 << 20;
/// Viewers served at once; more are turned away.
pub const MAX_VIEWERS: usize = 16;
/// How long a connection has to finish its WebSocket handshake.
const HANDSHAKE: Duration = Duration::from_secs(2);
/// The kernel's send buffer for a viewer's socket: with the queue and a batch, a viewer that
/// falls behind is at most about half a megabyte (a second or so of the paper's channels)
/// behind, and sees fresh messages once it catches up, instead of an ever older backlog.
const SEND_BUFFER: usize = 64 << 10;

/// The live server's counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveCounts {
    /// Viewers that connected.
    pub viewers: u64,
    /// Messages written to a viewer's socket.
    pub sent: u64,
    /// Messages dropped because a viewer was slow (its queue full).
    pub dropped: u64,
}

/// One message for the viewers.
struct Outgoing {
    channel: u32,
    time_ns: u64,
    data: Vec<u8>,
}

/// A connected viewer, as the encoder sees it.
struct Viewer {
    /// Channel id → subscription id.
    subscriptions: Mutex<HashMap<u32, u32>>,
    queue: SyncSender<Arc<Outgoing>>,
    gone: AtomicBool,
}

struct Shared {
    viewers: Mutex<Vec<Arc<Viewer>>>,
    stop: AtomicBool,
    connected: AtomicU64,
    sent: AtomicU64,
    dropped: AtomicU64,
    /// serverInfo and advertise, sent to each viewer as it connects.
    hello: [String; 2],
    /// Channels advertised (ids `1..=channels`).
    channels: usize,
}

/// The running server.
pub struct Live {
    shared: Arc<Shared>,
    accept: Option<JoinHandle<()>>,
    clients: Arc<Mutex<Vec<JoinHandle<()>>>>,
    addr: SocketAddr,
}

/// Binds `addr` (before the run, so a port in use is refused up front).
pub(crate) fn bind(addr: SocketAddr) -> std::io::Result<TcpListener> {
    let listener = TcpListener::bind(addr)?;
    listener.set_nonblocking(true)?;
    Ok(listener)
}

impl Live {
    /// Serves `layout` on `listener` until [`Live::stop`].
    pub(crate) fn start(listener: TcpListener, layout: &Layout, name: &str) -> Self {
        let addr = listener
            .local_addr()
            .expect("a bound listener has an address");
        let channels: Vec<_> = layout
            .channels
            .iter()
            .enumerate()
            .map(|(i, c)| {
                json!({
                    "id": i + 1,
                    "topic": c.topic,
                    "encoding": "json",
                    "schemaName": c.schema_name,
                    "schema": c.schema.to_string(),
                    "schemaEncoding": "jsonschema",
                })
            })
            .collect();
        let hello = [
            json!({
                "op": "serverInfo",
                "name": name,
                "capabilities": [],
                "supportedEncodings": [],
                "metadata": {},
                "sessionId": format!("{}", std::process::id()),
            })
            .to_string(),
            json!({"op": "advertise", "channels": channels}).to_string(),
        ];
        let shared = Arc::new(Shared {
            viewers: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
            connected: AtomicU64::new(0),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            hello,
            channels: layout.channels.len(),
        });
        let clients = Arc::new(Mutex::new(Vec::new()));
        let accept = {
            let (shared, clients) = (shared.clone(), clients.clone());
            std::thread::Builder::new()
                .name("foxglove-accept".into())
                .spawn(move || accept_loop(&listener, &shared, &clients))
                .expect("a thread starts")
        };
        Self {
            shared,
            accept: Some(accept),
            clients,
            addr,
        }
    }

    /// The address served.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Hands a message of the layout's channel `channel` to every viewer subscribed to it.
    pub(crate) fn send(&mut self, channel: usize, time_ns: u64, data: &[u8]) {
        let id = channel as u32 + 1;
        let viewers = self.shared.viewers.lock().expect("not poisoned");
        let mut message = None;
        for v in viewers.iter().filter(|v| !v.gone.load(Ordering::Relaxed)) {
            if !v
                .subscriptions
                .lock()
                .expect("not poisoned")
                .contains_key(&id)
            {
                continue;
            }
            let m = message.get_or_insert_with(|| {
                Arc::new(Outgoing {
                    channel: id,
                    time_ns,
                    data: data.to_vec(),
                })
            });
            match v.queue.try_send(m.clone()) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Disconnected(_)) => {}
            }
        }
    }

    /// Whether any viewer is connected (the encoder skips the live work otherwise).
    pub(crate) fn watched(&self) -> bool {
        let viewers = self.shared.viewers.lock().expect("not poisoned");
        viewers.iter().any(|v| !v.gone.load(Ordering::Relaxed))
    }

    /// Closes every connection and the listener; the counts.
    pub(crate) fn stop(mut self) -> LiveCounts {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        self.shared.viewers.lock().expect("not poisoned").clear();
        let clients = std::mem::take(&mut *self.clients.lock().expect("not poisoned"));
        for c in clients {
            let _ = c.join();
        }
        LiveCounts {
            viewers: self.shared.connected.load(Ordering::Relaxed),
            sent: self.shared.sent.load(Ordering::Relaxed),
            dropped: self.shared.dropped.load(Ordering::Relaxed),
        }
    }
}

impl Drop for Live {
    /// Tells the server's threads to end (an encoder that failed never called [`Live::stop`]):
    /// the port is given back as they do.
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
    }
}

fn accept_loop(listener: &TcpListener, shared: &Arc<Shared>, clients: &Mutex<Vec<JoinHandle<()>>>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let mut clients = clients.lock().expect("not poisoned");
                clients.retain(|c| !c.is_finished());
                if clients.len() >= MAX_VIEWERS {
                    log::warn!("viewer {peer} turned away: {MAX_VIEWERS} are connected");
                    continue;
                }
                let shared = shared.clone();
                let started = std::thread::Builder::new()
                    .name("foxglove-viewer".into())
                    .spawn(move || {
                        if let Err(e) = serve(stream, &shared) {
                            log::info!("viewer {peer}: {e}");
                        }
                    });
                match started {
                    Ok(handle) => clients.push(handle),
                    Err(e) => log::warn!("viewer {peer} turned away: no thread for it: {e}"),
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => {
                log::warn!("foxglove server: accepting a viewer: {e}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// Answers the handshake with the Foxglove subprotocol when the client offers it.
#[allow(clippy::result_large_err)]
fn choose_protocol(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
    let offered = request
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|h| h.to_str().ok())
        .flat_map(|h| h.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if offered {
        response.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            SUBPROTOCOL.parse().expect("a valid header value"),
        );
    }
    Ok(response)
}

/// One viewer's connection: the handshake, the hello, then its subscriptions read and its
/// queue written until it leaves or the server stops.
fn serve(stream: TcpStream, shared: &Shared) -> Result<(), tungstenite::Error> {
    stream.set_nonblocking(false)?;
    stream.set_nodelay(true)?;
    // A connection that never speaks must not hold its thread (and the run's end) for ever.
    stream.set_read_timeout(Some(HANDSHAKE))?;
    stream.set_write_timeout(Some(HANDSHAKE))?;
    rustix::net::sockopt::set_socket_send_buffer_size(&stream, SEND_BUFFER)
        .map_err(std::io::Error::from)?;
    let config = WebSocketConfig {
        max_write_buffer_size: MAX_MESSAGE,
        max_message_size: Some(MAX_CLIENT_MESSAGE),
        max_frame_size: Some(MAX_CLIENT_MESSAGE),
        ..WebSocketConfig::default()
    };
    let mut ws = tungstenite::accept_hdr_with_config(stream, choose_protocol, Some(config))
        .map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => e,
            tungstenite::HandshakeError::Interrupted(_) => {
                tungstenite::Error::Io(std::io::Error::from(ErrorKind::WouldBlock))
            }
        })?;
    ws.get_ref().set_read_timeout(Some(POLL))?;
    ws.get_ref().set_write_timeout(Some(POLL))?;
    for text in &shared.hello {
        ws.send(Message::Text(text.clone()))?;
    }
    let (queue, outgoing) = sync_channel(CLIENT_QUEUE);
    let viewer = Arc::new(Viewer {
        subscriptions: Mutex::new(HashMap::new()),
        queue,
        gone: AtomicBool::new(false),
    });
    shared
        .viewers
        .lock()
        .expect("not poisoned")
        .push(viewer.clone());
    shared.connected.fetch_add(1, Ordering::Relaxed);
    let r = talk(&mut ws, &viewer, &outgoing, shared);
    viewer.gone.store(true, Ordering::Relaxed);
    let _ = ws.close(None);
    let _ = ws.flush();
    r
}

fn would_block(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io) if matches!(io.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut))
}

fn talk(
    ws: &mut WebSocket<TcpStream>,
    viewer: &Viewer,
    outgoing: &Receiver<Arc<Outgoing>>,
    shared: &Shared,
) -> Result<(), tungstenite::Error> {
    // Whether the kernel has taken everything written so far: until it has, nothing more is
    // taken from the queue, which then fills, and the encoder drops (and counts) for this viewer.
    let mut flushed = true;
    while !shared.stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(t)) => subscribe(ws, viewer, &t, shared.channels),
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(e) if would_block(&e) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                return Ok(())
            }
            Err(e) => return Err(e),
        }
        if flushed {
            while let Ok(m) = outgoing.try_recv() {
                let sub = viewer
                    .subscriptions
                    .lock()
                    .expect("not poisoned")
                    .get(&m.channel)
                    .copied();
                let Some(sub) = sub else { continue };
                let mut frame = Vec::with_capacity(13 + m.data.len());
                frame.push(1);
                frame.extend_from_slice(&sub.to_le_bytes());
                frame.extend_from_slice(&m.time_ns.to_le_bytes());
                frame.extend_from_slice(&m.data);
                match ws.write(Message::Binary(frame)) {
                    Ok(()) => {
                        shared.sent.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) if would_block(&e) => {
                        shared.sent.fetch_add(1, Ordering::Relaxed);
                        break;
                    }
                    Err(e) => return Err(e),
                }
            }
        }
        flushed = match ws.flush() {
            Ok(()) => true,
            Err(e) if would_block(&e) => false,
            Err(e) => return Err(e),
        };
    }
    Ok(())
}

/// The most bytes a viewer's message may have: a subscription to every channel of a
/// 1,000-agent run is well under it.
pub const MAX_CLIENT_MESSAGE: usize = 1 << 20;

/// What a viewer may ask of this server: the one gate every text message from a viewer goes
/// through ([`client_op`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ClientOp {
    /// Subscribe: (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    /// Unsubscribe these subscription ids.
    Unsubscribe(Vec<u32>),
}

/// Why a viewer's message was refused (the viewer is told, in a `status` message).
#[derive(Debug, thiserror::Error)]
pub enum OpError {
    /// Not JSON.
    #[error("not JSON")]
    NotJson(#[source] serde_json::Error),
    /// Not an object with a string `op`.
    #[error("no `op`")]
    NoOp,
    /// An operation this server does not offer (it announces no capabilities).
    #[error("operation `{0}` is not supported")]
    Unsupported(String),
    /// A field missing or of the wrong type.
    #[error("`{op}`: `{field}` missing or not {what}")]
    Field {
        /// The operation.
        op: &'static str,
        /// The field.
        field: &'static str,
        /// What it must be.
        what: &'static str,
    },
    /// A channel id this server did not advertise.
    #[error("`subscribe`: channel {0} was not advertised")]
    UnknownChannel(u64),
}

/// A viewer's text message `text` as one of the operations this server offers, its channels
/// `1..=channels`.
pub fn client_op(text: &str, channels: usize) -> Result<ClientOp, OpError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(OpError::NotJson)?;
    let id = |v: &serde_json::Value| v.as_u64().and_then(|n| u32::try_from(n).ok());
    match v.get("op").and_then(serde_json::Value::as_str) {
        Some("subscribe") => {
            let field = |field, what| OpError::Field {
                op: "subscribe",
                field,
                what,
            };
            let list = v["subscriptions"]
                .as_array()
                .ok_or(field("subscriptions", "an array"))?;
            list.iter()
                .map(|s| {
                    let sub = id(&s["id"]).ok_or(field("id", "a 32-bit id"))?;
                    let ch = s["channelId"]
                        .as_u64()
                        .ok_or(field("channelId", "a number"))?;
                    match u32::try_from(ch) {
                        Ok(c) if (1..=channels as u64).contains(&ch) => Ok((sub, c)),
                        _ => Err(OpError::UnknownChannel(ch)),
                    }
                })
                .collect::<Result<_, _>>()
                .map(ClientOp::Subscribe)
        }
        Some("unsubscribe") => v["subscriptionIds"]
            .as_array()
            .and_then(|ids| ids.iter().map(id).collect::<Option<Vec<u32>>>())
            .map(ClientOp::Unsubscribe)
            .ok_or(OpError::Field {
                op: "unsubscribe",
                field: "subscriptionIds",
                what: "an array of 32-bit ids",
            }),
        Some(other) => Err(OpError::Unsupported(other.chars().take(64).collect())),
        None => Err(OpError::NoOp),
    }
}

/// Applies a viewer's text message to its subscriptions; a refused one is answered with a
/// `status` error (level 2) and changes nothing.
fn subscribe(ws: &mut WebSocket<TcpStream>, viewer: &Viewer, text: &str, channels: usize) {
    match client_op(text, channels) {
        Ok(ClientOp::Subscribe(pairs)) => {
            let mut subs = viewer.subscriptions.lock().expect("not poisoned");
            for (sub, channel) in pairs {
                subs.insert(channel, sub);
            }
        }
        Ok(ClientOp::Unsubscribe(ids)) => {
            let mut subs = viewer.subscriptions.lock().expect("not poisoned");
            subs.retain(|_, s| !ids.contains(s));
        }
        Err(e) => {
            let status = json!({"op": "status", "level": 2, "message": e.to_string()});
            let _ = ws.write(Message::Text(status.to_string()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_viewer_may_subscribe_to_advertised_channels_and_unsubscribe() {
        let sub =
            r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":1},{"id":7,"channelId":3}]}"#;
        assert_eq!(
            client_op(sub, 3).unwrap(),
            ClientOp::Subscribe(vec![(0, 1), (7, 3)])
        );
        let unsub = r#"{"op":"unsubscribe","subscriptionIds":[7]}"#;
        assert_eq!(client_op(unsub, 3).unwrap(), ClientOp::Unsubscribe(vec![7]));
    }

    #[test]
    fn anything_else_is_refused_by_name() {
        let refused = |text: &str| client_op(text, 3).unwrap_err();
        assert!(matches!(refused("{"), OpError::NotJson(_)));
        assert!(matches!(refused("[1]"), OpError::NoOp));
        assert!(
            matches!(refused(r#"{"op":"advertise"}"#), OpError::Unsupported(o) if o == "advertise")
        );
        let unknown = r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":4}]}"#;
        assert!(matches!(refused(unknown), OpError::UnknownChannel(4)));
        let zero = r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":0}]}"#;
        assert!(matches!(refused(zero), OpError::UnknownChannel(0)));
        let big = r#"{"op":"subscribe","subscriptions":[{"id":4294967296,"channelId":1}]}"#;
        assert!(matches!(refused(big), OpError::Field { field: "id", .. }));
        let ids = r#"{"op":"unsubscribe","subscriptionIds":[-1]}"#;
        assert!(matches!(
            refused(ids),
            OpError::Field {
                op: "unsubscribe",
                ..
            }
        ));
    }
}
