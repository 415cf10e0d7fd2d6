//! `loop --live [ADDR]`: the Foxglove WebSocket server (the `foxglove` crate's server). It
//! advertises the same channels, schemas and JSON messages as an MCAP recording
//! (`crate::io::record`: [`Topic`], one encoder), so the Foxglove app shows live what it would
//! show of the file. Log times are the simulated time in ns, as in the file.
//!
//! Clients may offer the subprotocol `foxglove.sdk.v1.1`, `foxglove.sdk.v1` (both negotiated by
//! the crate) or the ws-protocol's `foxglove.websocket.v1`, the same protocol as
//! `foxglove.sdk.v1` under its older name, which the crate refuses: [`shim`] listens on ADDR,
//! renames it in the handshake and relays the connection to the crate's server on a loopback
//! port of its own.
//!
//! Publishing never blocks the caller's loop: a message is built only when some client is
//! subscribed to its topic (otherwise a call only checks the channel's subscriber set), and each client has a
//! bounded queue ([`BACKLOG`] messages) whose oldest messages are dropped when a client reads
//! too slowly. The server runs on the `foxglove` crate's own background runtime and stops on
//! [`LiveServer::stop`], [`Sink::finish`](crate::io::record::Sink::finish) or drop.

pub mod shim;

use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpListener, ToSocketAddrs};
use std::sync::Arc;
use std::time::Duration;

use crate::io::record::{
    Encoder, Encoding, MESSAGE_ENCODING, RecordError, SCHEMA_ENCODING, Topic, Transport,
    log_time_ns,
};

/// Messages queued per client before the oldest are dropped.
pub const BACKLOG: usize = 1024;

/// How long stopping waits for client connections to close.
const STOP_WAIT: Duration = Duration::from_secs(2);

/// Why the live server did not start: names the address asked for and the step that failed.
/// The display is `live server on ADDR: …` for every variant; the underlying error is in the
/// display, not `source()`, as in [`RecordError`].
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// `addr` is not `HOST:PORT`, or its host does not resolve.
    #[error("live server on {addr}: not a HOST:PORT address ({error})")]
    Address { addr: String, error: std::io::Error },
    /// `addr` resolved to no address at all.
    #[error("live server on {addr}: the address resolves to nothing")]
    Unresolved { addr: String },
    /// The channel of `topic` could not be declared.
    #[error("live server on {addr}: channel {topic}: {error}")]
    Channel {
        addr: String,
        topic: &'static str,
        error: foxglove::FoxgloveError,
    },
    /// ADDR could not be listened on (e.g. the port is taken).
    #[error("live server on {addr}: cannot bind: {error}")]
    Bind { addr: String, error: std::io::Error },
    /// The WebSocket server did not start.
    #[error("live server on {addr}: {error}")]
    Start {
        addr: String,
        error: foxglove::FoxgloveError,
    },
    /// The listener in front of the WebSocket server did not start.
    #[error("live server on {addr}: {error}")]
    Front { addr: String, error: std::io::Error },
}

/// The WebSocket channels under a [`LiveServer`].
pub(crate) struct LiveOut {
    channels: Vec<Arc<foxglove::RawChannel>>,
}

impl Transport for LiveOut {
    fn wants(&self, topic: Topic) -> bool {
        self.channels[topic.index()].has_sinks()
    }

    fn send(&mut self, topic: Topic, t_s: f64, json: &[u8]) -> Result<(), RecordError> {
        // Queues the message for each subscribed client; never waits on a client.
        self.channels[topic.index()].log_with_meta(
            json,
            foxglove::PartialMetadata::with_log_time(log_time_ns(t_s)),
        );
        Ok(())
    }
}

/// A running live server: a [`Sink`](crate::io::record::Sink) that publishes to connected Foxglove clients.
pub struct LiveServer {
    out: LiveOut,
    enc: Encoder,
    handle: Option<foxglove::WebSocketServerHandle>,
    front: shim::Front,
    addr: SocketAddr,
    // Owns the channels; dropped last.
    _context: Arc<foxglove::Context>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.addr)
            .field("running", &self.handle.is_some())
            .finish_non_exhaustive()
    }
}

impl LiveServer {
    /// Serve on `addr` (`HOST:PORT`, e.g. `127.0.0.1:8765`; port 0 picks a free one, see
    /// [`LiveServer::local_addr`]) for a run on electrodes `electrode_names`.
    ///
    /// Call it from a plain thread: the server runs on the `foxglove` crate's own runtime, and
    /// starting it from inside an async (tokio) runtime would panic in that crate.
    pub fn start(addr: &str, electrode_names: &[String]) -> Result<LiveServer, LiveError> {
        let resolved = addr
            .to_socket_addrs()
            .map_err(|error| LiveError::Address {
                addr: addr.to_string(),
                error,
            })?
            .next()
            .ok_or_else(|| LiveError::Unresolved {
                addr: addr.to_string(),
            })?;
        let listener = TcpListener::bind(resolved).map_err(|error| LiveError::Bind {
            addr: addr.to_string(),
            error,
        })?;
        // The crate's server, behind the listener, on the loopback interface of the same family.
        let loopback = match resolved.ip() {
            IpAddr::V4(_) => IpAddr::V4(Ipv4Addr::LOCALHOST),
            IpAddr::V6(_) => IpAddr::V6(Ipv6Addr::LOCALHOST),
        };
        // The crate binds "{host}:{port}", so an IPv6 host needs its brackets.
        let host = match loopback {
            IpAddr::V4(a) => a.to_string(),
            IpAddr::V6(a) => format!("[{a}]"),
        };
        // A context of our own: the channels are this server's only (tests run several).
        let context = foxglove::Context::new();
        let mut channels = Vec::with_capacity(Topic::ALL.len());
        for topic in Topic::ALL {
            let ch = context
                .channel_builder(topic.name())
                .message_encoding(MESSAGE_ENCODING)
                .schema(foxglove::Schema::new(
                    topic.schema_name(),
                    SCHEMA_ENCODING,
                    topic.schema(),
                ))
                .build_raw()
                .map_err(|error| LiveError::Channel {
                    addr: addr.to_string(),
                    topic: topic.name(),
                    error,
                })?;
            channels.push(ch);
        }
        let handle = foxglove::WebSocketServer::new()
            .name("culturesim")
            .bind(host, 0)
            .message_backlog_size(BACKLOG)
            .context(&context)
            .start_blocking()
            .map_err(|error| LiveError::Start {
                addr: addr.to_string(),
                error,
            })?;
        let front = match shim::Front::start(listener, SocketAddr::new(loopback, handle.port())) {
            Ok(front) => front,
            Err(error) => {
                // No client has come yet: dropping the shutdown handle ends the server at once.
                drop(handle.stop());
                return Err(LiveError::Front {
                    addr: addr.to_string(),
                    error,
                });
            }
        };
        let addr = front.local_addr();
        Ok(LiveServer {
            out: LiveOut { channels },
            enc: Encoder::new(electrode_names),
            handle: Some(handle),
            front,
            addr,
            _context: context,
        })
    }

    /// The address the server listens on (with the chosen port when started on port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The WebSocket URL to open in Foxglove (`ws://HOST:PORT`).
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Clients connected now.
    pub fn client_count(&self) -> usize {
        self.handle.as_ref().map_or(0, |h| h.client_count())
    }

    /// Whether some client is subscribed to `topic` now.
    pub fn is_subscribed(&self, topic: Topic) -> bool {
        self.out.wants(topic)
    }

    /// Stop serving: clients are disconnected (waiting at most 2 s for them) and the port is
    /// released. Dropping the server does the same.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        let Some(handle) = self.handle.take() else {
            return;
        };
        // No new clients; the port is free from here on.
        self.front.stop_accepting();
        let closing = handle.stop();
        // Wait for the client tasks on a thread of our own (a blocking wait must not run on an
        // async runtime the caller may be on), for a bounded time.
        let (tx, rx) = std::sync::mpsc::channel();
        let waiter = std::thread::Builder::new()
            .name("live-stop".into())
            .spawn(move || {
                closing.wait_blocking();
                let _ = tx.send(());
            });
        if waiter.is_ok() {
            let _ = rx.recv_timeout(STOP_WAIT);
        }
        // Otherwise `closing` was dropped with the failed spawn, which aborts the client tasks.
        // The server has closed its side of each relayed connection (its Close frame relayed);
        // close what is left, e.g. a client that stopped reading.
        self.front.close_all();
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl Encoding for LiveServer {
    type Out = LiveOut;

    fn parts(&mut self) -> (&mut Encoder, &mut LiveOut) {
        (&mut self.enc, &mut self.out)
    }

    fn close(self) -> Result<(), RecordError> {
        self.stop();
        Ok(())
    }
}
