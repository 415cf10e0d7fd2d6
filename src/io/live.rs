//! `loop --live [ADDR]`: the Foxglove WebSocket server (the `foxglove` crate's server, protocol
//! `foxglove.sdk.v1`/`v1.1`). It advertises the same channels, schemas and JSON messages as an
//! MCAP recording (`crate::io::record`: [`Topic`], one encoder), so the Foxglove app shows live what
//! it would show of the file. Log times are the simulated time in ns, as in the file.
//!
//! Publishing never blocks the caller's loop: a message is built only when some client is
//! subscribed to its topic (otherwise a call only checks the channel's subscriber set), and each client has a
//! bounded queue ([`BACKLOG`] messages) whose oldest messages are dropped when a client reads
//! too slowly. The server runs on the `foxglove` crate's own background runtime and stops on
//! [`LiveServer::stop`], [`Sink::finish`](crate::io::record::Sink::finish) or drop.

use std::net::{SocketAddr, ToSocketAddrs};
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
    /// The WebSocket server did not start (e.g. the port is taken).
    #[error("live server on {addr}: {error}")]
    Start {
        addr: String,
        error: foxglove::FoxgloveError,
    },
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
        // The server binds "{host}:{port}", so an IPv6 host needs its brackets.
        let host = match resolved {
            SocketAddr::V4(a) => a.ip().to_string(),
            SocketAddr::V6(a) => format!("[{}]", a.ip()),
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
            .bind(host, resolved.port())
            .message_backlog_size(BACKLOG)
            .context(&context)
            .start_blocking()
            .map_err(|error| LiveError::Start {
                addr: addr.to_string(),
                error,
            })?;
        let addr = SocketAddr::new(resolved.ip(), handle.port());
        Ok(LiveServer {
            out: LiveOut { channels },
            enc: Encoder::new(electrode_names),
            handle: Some(handle),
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
