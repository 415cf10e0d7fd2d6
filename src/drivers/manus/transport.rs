//! Moving frames: the [`Transport`] trait, its SocketCAN implementation ([`SocketCanTransport`];
//! the user sets 250 kbit/s on the interface) and an in-memory bus ([`MemoryBus`]) with two ends,
//! one for the driver and one for the emulator. [`Link`] wraps a transport and writes every
//! frame sent and received to a candump log.

use std::collections::VecDeque;
use std::io;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use super::candump::CandumpWriter;
use super::protocol::Frame;

/// A CAN bus as seen from one node.
pub trait Transport: Send {
    /// Put one frame on the bus.
    fn send(&mut self, frame: &Frame) -> io::Result<()>;
    /// The next frame, waiting at most `timeout` (zero: only what is already there); `None`
    /// when nothing came.
    fn recv(&mut self, timeout: Duration) -> io::Result<Option<Frame>>;
}

/// Frames travelling one way on the memory bus.
#[derive(Debug, Default)]
struct Lane {
    queue: Mutex<VecDeque<Frame>>,
    ready: Condvar,
}

/// Most frames a lane holds; older frames are dropped beyond it (a bus does not buffer forever).
const LANE_CAPACITY: usize = 4096;

impl Lane {
    fn push(&self, f: Frame) {
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        if q.len() >= LANE_CAPACITY {
            q.pop_front();
        }
        q.push_back(f);
        self.ready.notify_one();
    }

    fn pop(&self, timeout: Duration) -> Option<Frame> {
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        if q.is_empty() && !timeout.is_zero() {
            q = self
                .ready
                .wait_timeout_while(q, timeout, |q| q.is_empty())
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        q.pop_front()
    }
}

/// An in-memory CAN bus between two nodes: what one end sends, the other receives, in order.
pub struct MemoryBus;

impl MemoryBus {
    /// The two ends: (driver side, arm side).
    pub fn pair() -> (MemoryEnd, MemoryEnd) {
        let a = Arc::new(Lane::default());
        let b = Arc::new(Lane::default());
        (
            MemoryEnd {
                tx: a.clone(),
                rx: b.clone(),
            },
            MemoryEnd { tx: b, rx: a },
        )
    }
}

/// One end of a [`MemoryBus`].
#[derive(Debug, Clone)]
pub struct MemoryEnd {
    tx: Arc<Lane>,
    rx: Arc<Lane>,
}

impl Transport for MemoryEnd {
    fn send(&mut self, frame: &Frame) -> io::Result<()> {
        self.tx.push(*frame);
        Ok(())
    }
    fn recv(&mut self, timeout: Duration) -> io::Result<Option<Frame>> {
        Ok(self.rx.pop(timeout))
    }
}

/// A raw SocketCAN socket bound to one interface.
pub struct SocketCanTransport {
    socket: socketcan::CanSocket,
    iface: String,
}

/// Why a string is not a network interface name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IfaceNameError {
    #[error("--can {0:?}: an interface name has 1 to 15 characters (e.g. can0)")]
    Length(String),
    #[error("--can {name:?}: {c:?} cannot appear in an interface name")]
    Character { name: String, c: char },
}

/// Why a SocketCAN interface did not open.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error(transparent)]
    Name(#[from] IfaceNameError),
    /// The OS error is part of the message (with a hint for the common ones), so it is not
    /// also a `source()`: `{:#}` would print it twice.
    #[error("cannot open CAN interface {iface}: {error}{hint}")]
    Socket {
        iface: String,
        error: io::Error,
        hint: &'static str,
    },
}

/// Why an interface name is not one.
pub fn check_iface_name(name: &str) -> Result<(), IfaceNameError> {
    // IFNAMSIZ is 16 with the NUL.
    if name.is_empty() || name.len() > 15 {
        return Err(IfaceNameError::Length(name.to_string()));
    }
    if let Some(c) = name
        .chars()
        .find(|c| c.is_whitespace() || *c == '/' || *c == ':' || c.is_control() || !c.is_ascii())
    {
        return Err(IfaceNameError::Character {
            name: name.to_string(),
            c,
        });
    }
    Ok(())
}

impl SocketCanTransport {
    /// Open `iface` (it must exist and be up; set its bitrate with
    /// `ip link set IFACE type can bitrate 250000`).
    pub fn open(iface: &str) -> Result<SocketCanTransport, OpenError> {
        use socketcan::Socket;
        check_iface_name(iface)?;
        let socket = socketcan::CanSocket::open(iface).map_err(|error| {
            let hint = match error.raw_os_error() {
                Some(19) => " (no such interface: list them with `ip link`)",
                Some(97) => {
                    " (this kernel has no SocketCAN support: load the can and can_raw modules)"
                }
                _ => "",
            };
            OpenError::Socket {
                iface: iface.to_string(),
                error,
                hint,
            }
        })?;
        Ok(SocketCanTransport {
            socket,
            iface: iface.to_string(),
        })
    }

    pub fn iface(&self) -> &str {
        &self.iface
    }
}

impl Transport for SocketCanTransport {
    fn send(&mut self, frame: &Frame) -> io::Result<()> {
        use socketcan::{EmbeddedFrame, ExtendedId, Id, Socket, StandardId};
        let id: Id = if frame.is_extended() {
            ExtendedId::new(frame.id()).map(Id::Extended)
        } else {
            u16::try_from(frame.id())
                .ok()
                .and_then(StandardId::new)
                .map(Id::Standard)
        }
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "bad CAN id"))?;
        let f = if frame.is_remote() {
            socketcan::CanFrame::new_remote(id, frame.len())
        } else {
            socketcan::CanFrame::new(id, frame.data())
        }
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "bad CAN frame"))?;
        self.socket.write_frame(&f)
    }

    fn recv(&mut self, timeout: Duration) -> io::Result<Option<Frame>> {
        use socketcan::{EmbeddedFrame, Frame as _, Socket};
        let timeout = timeout.max(Duration::from_micros(1));
        match self.socket.read_frame_timeout(timeout) {
            Ok(f) => {
                if matches!(f, socketcan::CanFrame::Error(_)) {
                    return Err(io::Error::other(format!(
                        "CAN error frame on {} (bus errors: check bitrate and termination)",
                        self.iface
                    )));
                }
                Frame::with_flags(
                    f.raw_id(),
                    f.is_extended(),
                    f.is_remote_frame(),
                    f.data(),
                    f.dlc(),
                )
                .map(Some)
                .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e.to_string()))
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut
                        | io::ErrorKind::WouldBlock
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }
}

/// A transport plus the candump log of everything that crosses it.
pub struct Link {
    transport: Box<dyn Transport>,
    log: Option<CandumpWriter>,
    /// The log failed to write once (reported once, then logging stops).
    pub log_error: Option<String>,
}

impl Link {
    pub fn new(transport: Box<dyn Transport>, log: Option<CandumpWriter>) -> Link {
        Link {
            transport,
            log,
            log_error: None,
        }
    }

    fn record(&mut self, t_us: u64, f: &Frame) {
        if let Some(log) = &mut self.log
            && let Err(e) = log.write(t_us, f)
        {
            self.log_error = Some(format!("--can-log {}: {e}", log.path().display()));
            self.log = None;
        }
    }

    /// Send and log (with time `t_us`, microseconds).
    pub fn send(&mut self, f: &Frame, t_us: u64) -> io::Result<()> {
        self.transport.send(f)?;
        self.record(t_us, f);
        Ok(())
    }

    /// Receive and log; `t_us` gives the time after the wait.
    pub fn recv(&mut self, timeout: Duration, t_us: impl Fn() -> u64) -> io::Result<Option<Frame>> {
        let f = self.transport.recv(timeout)?;
        if let Some(f) = &f {
            let t = t_us();
            self.record(t, f);
        }
        Ok(f)
    }

    pub fn flush(&mut self) {
        if let Some(log) = &mut self.log
            && let Err(e) = log.flush()
        {
            self.log_error = Some(format!("--can-log {}: {e}", log.path().display()));
            self.log = None;
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_bus_delivers_in_order_to_the_other_end_only() {
        let (mut a, mut b) = MemoryBus::pair();
        let f1 = Frame::new(0x350, &[1; 8]).unwrap();
        let f2 = Frame::new(0x37F, &[]).unwrap();
        b.send(&f1).unwrap();
        b.send(&f2).unwrap();
        assert_eq!(b.recv(Duration::ZERO).unwrap(), None);
        assert_eq!(a.recv(Duration::ZERO).unwrap(), Some(f1));
        assert_eq!(a.recv(Duration::from_millis(1)).unwrap(), Some(f2));
        assert_eq!(a.recv(Duration::from_millis(1)).unwrap(), None);
    }

    #[test]
    fn memory_bus_wakes_a_waiting_receiver() {
        let (mut a, mut b) = MemoryBus::pair();
        let t = std::thread::spawn(move || a.recv(Duration::from_secs(5)).unwrap());
        std::thread::sleep(Duration::from_millis(20));
        let f = Frame::new(0x360, &[2; 8]).unwrap();
        b.send(&f).unwrap();
        assert_eq!(t.join().unwrap(), Some(f));
    }

    #[test]
    fn interface_names_are_checked() {
        assert!(check_iface_name("can0").is_ok());
        assert!(check_iface_name("").is_err());
        assert!(check_iface_name("a-very-long-interface").is_err());
        assert!(check_iface_name("can 0").is_err());
        assert!(check_iface_name("../can0").is_err());
    }

    #[test]
    fn opening_a_missing_interface_is_a_clear_error() {
        let e = SocketCanTransport::open("nocan7")
            .err()
            .expect("no such interface here");
        let msg = format!("{e:#}");
        assert!(msg.contains("cannot open CAN interface nocan7"), "{msg}");
    }
}
