//! The live server's front door: a TCP listener in front of the `foxglove` crate's WebSocket
//! server that also lets in clients offering only the older subprotocol name.
//!
//! The crate's server (0.30.3, the newest release) negotiates `foxglove.sdk.v1.1` and
//! `foxglove.sdk.v1` only, and answers HTTP 400 to a client that offers neither. Clients of the
//! Foxglove ws-protocol (`@foxglove/ws-protocol`, `foxglove-websocket`, Lichtblick, older
//! Foxglove apps) offer `foxglove.websocket.v1`, which is the same protocol on the wire as
//! `foxglove.sdk.v1`: the same JSON ops (`serverInfo`, `advertise` with inline schemas,
//! `subscribe`, …) and binary frames (`MessageData`: opcode 1, subscription id, log time,
//! payload). `foxglove.sdk.v1.1` is not: its `advertise` refers to a per-connection schema table.
//!
//! So each connection's upgrade request is read here (with `httparse`, at most [`MAX_HEAD`]
//! bytes, within [`HANDSHAKE_TIMEOUT`]):
//! - one that offers a `foxglove.sdk.*` name goes to the crate's server unchanged;
//! - one that offers only `foxglove.websocket.v1` goes with that header replaced by
//!   `foxglove.sdk.v1`, and the server's `101` answer comes back with `foxglove.websocket.v1`
//!   (the `Sec-WebSocket-Accept` key depends only on the client's key, so it stays valid);
//! - one that offers none of them gets HTTP 400 naming the subprotocols accepted.
//!
//! After the handshake the bytes are relayed both ways unchanged (two threads, 8 KiB buffers),
//! so the frames are the crate's own. At most [`MAX_CLIENTS`] connections are served at once.
//! The crate's server listens on the loopback interface only, on a port of its own.

use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// The ws-protocol's name for the protocol, accepted here and served as `foxglove.sdk.v1`.
pub const LEGACY: &str = "foxglove.websocket.v1";
/// The crate's names for it, negotiated by the crate's server itself.
pub const SDK_V1: &str = "foxglove.sdk.v1";
pub const SDK_V1_1: &str = "foxglove.sdk.v1.1";
/// Every subprotocol a client may offer, newest first.
pub const SUBPROTOCOLS: [&str; 3] = [SDK_V1_1, SDK_V1, LEGACY];

/// The longest request (or response) head read before the upgrade.
pub const MAX_HEAD: usize = 16 * 1024;
/// Headers of a head at most.
const MAX_HEADERS: usize = 64;
/// Connections served at once; one more is answered HTTP 503.
pub const MAX_CLIENTS: usize = 64;
/// How long a client (and the crate's server) has to complete its handshake.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);
/// How often the accept loop looks whether it should stop.
const ACCEPT_POLL: Duration = Duration::from_millis(20);

/// The listener in front of the crate's server, and the connections it relays.
pub(super) struct Front {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
    conns: Conns,
}

/// The client side of each relayed connection, so that stopping can close them all.
type Conns = Arc<Mutex<HashMap<u64, TcpStream>>>;

impl Front {
    /// Relay the connections of `listener` to the crate's server on `inner`.
    pub(super) fn start(listener: TcpListener, inner: SocketAddr) -> io::Result<Front> {
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let conns: Conns = Arc::default();
        let accept = {
            let (stop, conns) = (stop.clone(), conns.clone());
            std::thread::Builder::new()
                .name("live-accept".into())
                .spawn(move || accept_loop(listener, inner, &stop, &conns))?
        };
        Ok(Front {
            addr,
            stop,
            accept: Some(accept),
            conns,
        })
    }

    pub(super) fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stop accepting: the listener is closed (its port free) when this returns.
    pub(super) fn stop_accepting(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }

    /// Close every connection still relayed (after the crate's server has said goodbye).
    pub(super) fn close_all(&self) {
        for s in lock(&self.conns).values() {
            let _ = s.shutdown(Shutdown::Both);
        }
    }
}

impl Drop for Front {
    fn drop(&mut self) {
        self.stop_accepting();
    }
}

fn lock(conns: &Conns) -> std::sync::MutexGuard<'_, HashMap<u64, TcpStream>> {
    // A relay thread never panics holding the lock, but a poisoned map is still a valid map.
    conns.lock().unwrap_or_else(|p| p.into_inner())
}

fn accept_loop(listener: TcpListener, inner: SocketAddr, stop: &AtomicBool, conns: &Conns) {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    while !stop.load(Ordering::Relaxed) {
        let client = match listener.accept() {
            Ok((client, _)) => client,
            // WouldBlock: nobody waiting; anything else (e.g. out of descriptors): try later.
            Err(_) => {
                std::thread::sleep(ACCEPT_POLL);
                continue;
            }
        };
        let id = NEXT.fetch_add(1, Ordering::Relaxed);
        let registered = client.set_nonblocking(false).is_ok()
            && client.try_clone().is_ok_and(|c| {
                let mut map = lock(conns);
                map.len() < MAX_CLIENTS && map.insert(id, c).is_none()
            });
        if !registered {
            refuse(
                client,
                "503 Service Unavailable",
                &format!("culturesim live view: too many connections (at most {MAX_CLIENTS})"),
            );
            continue;
        }
        let conns2 = conns.clone();
        // If the thread does not start, the closure (and `client` with it) is dropped.
        let _ = std::thread::Builder::new()
            .name("live-conn".into())
            .spawn(move || {
                serve(client, inner);
                lock(&conns2).remove(&id);
            })
            .map_err(|_| lock(conns).remove(&id));
    }
}

/// Answer `status` with `reason` as a plain-text body, and close.
fn refuse(mut client: TcpStream, status: &str, reason: &str) {
    let body = format!("{reason}\n");
    let msg = format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain; charset=utf-8\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = client.set_write_timeout(Some(HANDSHAKE_TIMEOUT));
    let _ = client.write_all(msg.as_bytes());
    let _ = client.shutdown(Shutdown::Write);
    // Let the client read the answer before the socket goes (a close with unread input resets).
    let _ = client.set_read_timeout(Some(Duration::from_millis(200)));
    let _ = io::copy(&mut (&client).take(MAX_HEAD as u64), &mut io::sink());
}

/// What to do with a client's upgrade request.
#[derive(Debug, PartialEq, Eq)]
enum Route {
    /// It offers a name the crate's server negotiates: pass it on unchanged.
    Sdk,
    /// It offers only `foxglove.websocket.v1`: rename it both ways.
    Legacy,
}

/// The route for the subprotocols a client offered (exact tokens, as the crate compares).
fn route<'a>(offered: impl IntoIterator<Item = &'a str>) -> Option<Route> {
    let mut legacy = false;
    for name in offered {
        match name {
            SDK_V1 | SDK_V1_1 => return Some(Route::Sdk),
            LEGACY => legacy = true,
            _ => {}
        }
    }
    legacy.then_some(Route::Legacy)
}

/// The comma-separated tokens of every `Sec-WebSocket-Protocol` header.
fn offered<'a>(headers: &'a [httparse::Header<'a>]) -> impl Iterator<Item = &'a str> {
    headers
        .iter()
        .filter(|h| h.name.eq_ignore_ascii_case("sec-websocket-protocol"))
        .flat_map(|h| std::str::from_utf8(h.value).unwrap_or_default().split(','))
        .map(str::trim)
        .filter(|t| !t.is_empty())
}

/// A head (start line and headers) read whole, and the bytes read past it.
struct Head {
    head: Vec<u8>,
    rest: Vec<u8>,
}

/// Read until `complete` finds the end of a head (returns its length), at most [`MAX_HEAD`].
fn read_head(
    s: &mut TcpStream,
    complete: impl Fn(&[u8]) -> Result<Option<usize>, httparse::Error>,
) -> Result<Head, String> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        let n = match s.read(&mut chunk) {
            Ok(0) => return Err("the connection closed before the end of the HTTP head".into()),
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                return Err(format!(
                    "no complete HTTP head within {} s",
                    HANDSHAKE_TIMEOUT.as_secs()
                ));
            }
            Err(e) => return Err(format!("reading the HTTP head: {e}")),
        };
        buf.extend_from_slice(&chunk[..n]);
        match complete(&buf) {
            Ok(Some(len)) => {
                let rest = buf.split_off(len);
                return Ok(Head { head: buf, rest });
            }
            Ok(None) if buf.len() < MAX_HEAD => {}
            Ok(None) => return Err(format!("HTTP head longer than {MAX_HEAD} bytes")),
            Err(e) => return Err(format!("malformed HTTP head: {e}")),
        }
    }
}

fn complete(status: httparse::Status<usize>) -> Option<usize> {
    match status {
        httparse::Status::Complete(len) => Some(len),
        httparse::Status::Partial => None,
    }
}

fn request_len(buf: &[u8]) -> Result<Option<usize>, httparse::Error> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    Ok(complete(httparse::Request::new(&mut headers).parse(buf)?))
}

fn response_len(buf: &[u8]) -> Result<Option<usize>, httparse::Error> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    Ok(complete(httparse::Response::new(&mut headers).parse(buf)?))
}

/// `headers` with every `Sec-WebSocket-Protocol` header replaced by one naming `protocol`.
fn write_headers(out: &mut Vec<u8>, headers: &[httparse::Header<'_>], protocol: &str) {
    for h in headers {
        if !h.name.eq_ignore_ascii_case("sec-websocket-protocol") {
            out.extend_from_slice(h.name.as_bytes());
            out.extend_from_slice(b": ");
            out.extend_from_slice(h.value);
            out.extend_from_slice(b"\r\n");
        }
    }
    out.extend_from_slice(format!("Sec-WebSocket-Protocol: {protocol}\r\n\r\n").as_bytes());
}

/// The route of a complete request head, or why it is refused.
fn route_request(head: &[u8]) -> Result<Route, String> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut req = httparse::Request::new(&mut headers);
    req.parse(head)
        .map_err(|e| format!("malformed HTTP head: {e}"))?;
    route(offered(req.headers)).ok_or_else(|| {
        let got: String = offered(req.headers)
            .collect::<Vec<_>>()
            .join(", ")
            .chars()
            .filter(|c| c.is_ascii_graphic() || *c == ' ')
            .take(200)
            .collect();
        format!(
            "culturesim live view: no Foxglove WebSocket subprotocol offered (Sec-WebSocket-Protocol: {}); \
             offer one of {}",
            if got.is_empty() { "none" } else { &got },
            SUBPROTOCOLS.join(", ")
        )
    })
}

/// The request head with the legacy name replaced by `foxglove.sdk.v1`.
fn legacy_request(head: &[u8]) -> Vec<u8> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut req = httparse::Request::new(&mut headers);
    // Parsed whole before (route_request), so it parses again.
    let _ = req.parse(head);
    let mut out = Vec::with_capacity(head.len());
    out.extend_from_slice(
        format!(
            "{} {} HTTP/1.{}\r\n",
            req.method.unwrap_or("GET"),
            req.path.unwrap_or("/"),
            req.version.unwrap_or(1)
        )
        .as_bytes(),
    );
    write_headers(&mut out, req.headers, SDK_V1);
    out
}

/// The server's answer to a renamed request, for the client: a `101` that chose
/// `foxglove.sdk.v1` comes back naming `foxglove.websocket.v1`; any other answer (a refusal of
/// the crate's) passes unchanged. Err: a `101` with another subprotocol.
fn legacy_response(head: Vec<u8>) -> Result<Vec<u8>, String> {
    let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut res = httparse::Response::new(&mut headers);
    res.parse(&head)
        .map_err(|e| format!("the live server's answer is malformed: {e}"))?;
    if res.code != Some(101) {
        return Ok(head);
    }
    let chosen: Vec<&str> = offered(res.headers).collect();
    if chosen != [SDK_V1] {
        return Err(format!(
            "the live server chose the subprotocol {chosen:?} where {SDK_V1} was asked for"
        ));
    }
    let mut out = Vec::with_capacity(head.len() + 8);
    out.extend_from_slice(
        format!(
            "HTTP/1.1 101 {}\r\n",
            res.reason.unwrap_or("Switching Protocols")
        )
        .as_bytes(),
    );
    write_headers(&mut out, res.headers, LEGACY);
    Ok(out)
}

/// One client: its handshake, then the relay until either side closes.
fn serve(mut client: TcpStream, inner: SocketAddr) {
    let _ = client.set_read_timeout(Some(HANDSHAKE_TIMEOUT));
    let _ = client.set_write_timeout(Some(HANDSHAKE_TIMEOUT));
    let req = match read_head(&mut client, request_len) {
        Ok(req) => req,
        Err(reason) => {
            return refuse(
                client,
                "400 Bad Request",
                &format!("culturesim live view: {reason}"),
            );
        }
    };
    let route = match route_request(&req.head) {
        Ok(route) => route,
        Err(reason) => return refuse(client, "400 Bad Request", &reason),
    };
    let Ok(mut server) = TcpStream::connect_timeout(&inner, HANDSHAKE_TIMEOUT) else {
        return refuse(
            client,
            "503 Service Unavailable",
            "culturesim live view: the live server is stopping",
        );
    };
    let _ = server.set_read_timeout(Some(HANDSHAKE_TIMEOUT));
    let _ = server.set_write_timeout(Some(HANDSHAKE_TIMEOUT));
    let head = match route {
        Route::Sdk => req.head,
        Route::Legacy => legacy_request(&req.head),
    };
    if server
        .write_all(&head)
        .and_then(|()| server.write_all(&req.rest))
        .is_err()
    {
        return refuse(
            client,
            "503 Service Unavailable",
            "culturesim live view: the live server closed the connection",
        );
    }
    if route == Route::Legacy {
        let answer = read_head(&mut server, response_len).and_then(|res| {
            legacy_response(res.head).map(|head| Head {
                head,
                rest: res.rest,
            })
        });
        match answer {
            Ok(res) => {
                if client
                    .write_all(&res.head)
                    .and_then(|()| client.write_all(&res.rest))
                    .is_err()
                {
                    return;
                }
            }
            Err(reason) => {
                return refuse(
                    client,
                    "502 Bad Gateway",
                    &format!("culturesim live view: {reason}"),
                );
            }
        }
    }
    for s in [&client, &server] {
        let _ = s.set_read_timeout(None);
        let _ = s.set_write_timeout(None);
    }
    relay(client, server);
}

/// Copy bytes both ways until the server closes (or the client, which closes the server side).
fn relay(client: TcpStream, server: TcpStream) {
    let up =
        match (client.try_clone(), server.try_clone()) {
            (Ok(mut from), Ok(mut to)) => std::thread::Builder::new()
                .name("live-relay".into())
                .spawn(move || {
                    let _ = io::copy(&mut from, &mut to);
                    // The client is done: the server sees the end, closes, and the loop below ends.
                    let _ = to.shutdown(Shutdown::Write);
                }),
            _ => return,
        };
    let Ok(up) = up else { return };
    let _ = io::copy(&mut &server, &mut &client);
    // The server closed (or the client went): nothing more goes either way.
    let _ = client.shutdown(Shutdown::Both);
    let _ = server.shutdown(Shutdown::Both);
    let _ = up.join();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_follow_the_offered_names_exactly() {
        assert_eq!(route([LEGACY]), Some(Route::Legacy));
        assert_eq!(route([SDK_V1]), Some(Route::Sdk));
        assert_eq!(route([SDK_V1_1]), Some(Route::Sdk));
        assert_eq!(route([LEGACY, SDK_V1_1]), Some(Route::Sdk));
        assert_eq!(route(["x", LEGACY]), Some(Route::Legacy));
        for none in [
            "",
            "foxglove.websocket.v2",
            "foxglove.sdk.v2",
            "Foxglove.websocket.v1",
        ] {
            assert_eq!(route([none]), None, "{none}");
        }
    }

    #[test]
    fn the_legacy_name_is_renamed_both_ways_and_nothing_else() {
        let req = b"GET /live HTTP/1.1\r\nHost: h\r\nUpgrade: websocket\r\n\
                    Sec-WebSocket-Protocol: x, foxglove.websocket.v1\r\n\
                    Sec-WebSocket-Key: k==\r\n\r\n";
        assert_eq!(route_request(req), Ok(Route::Legacy));
        assert_eq!(
            String::from_utf8(legacy_request(req)).unwrap(),
            "GET /live HTTP/1.1\r\nHost: h\r\nUpgrade: websocket\r\nSec-WebSocket-Key: k==\r\n\
             Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        );
        let res =
            b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\
                    sec-websocket-accept: a=\r\n\r\n";
        assert_eq!(
            String::from_utf8(legacy_response(res.to_vec()).unwrap()).unwrap(),
            "HTTP/1.1 101 Switching Protocols\r\nsec-websocket-accept: a=\r\n\
             Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
        );
        // The crate's refusals pass unchanged; a 101 on another subprotocol is an error.
        let no = b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n".to_vec();
        assert_eq!(legacy_response(no.clone()).unwrap(), no);
        let v11 = b"HTTP/1.1 101 OK\r\nsec-websocket-protocol: foxglove.sdk.v1.1\r\n\r\n";
        assert!(legacy_response(v11.to_vec()).is_err());
    }

    #[test]
    fn refusals_name_what_was_offered_and_what_is_accepted() {
        let e = route_request(b"GET / HTTP/1.1\r\nHost: h\r\n\r\n").unwrap_err();
        assert!(e.contains("(Sec-WebSocket-Protocol: none)"), "{e}");
        assert!(e.contains(&SUBPROTOCOLS.join(", ")), "{e}");
        let e = route_request(b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: a\x01b\r\n\r\n");
        assert!(e.is_err());
        assert!(route_request(b"\x00\x01 nonsense\r\n\r\n").is_err());
    }
}
