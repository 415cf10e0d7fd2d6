//! The two runtimes of the Manus driver. `Stepped`: the emulator and the [`Core`] in one
//! thread in simulated time, advanced cycle by cycle (deterministic: the same calls give the
//! same frames). `Threaded`: a bus thread services any [`Transport`] in wall time (a SocketCAN
//! interface, or the emulator paced by its own thread), holding the core behind a mutex so
//! `command` only sets the request. The constructors of [`ManusDriver`] live here too.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::{Core, Event, ManusDriver};
use crate::drivers::manus::ManusConfig;
use crate::drivers::manus::candump::CandumpWriter;
use crate::drivers::manus::emulator::{self, Emulator, EmulatorConfig};
use crate::drivers::manus::error::ManusError;
use crate::drivers::manus::transport::{Link, MemoryBus, MemoryEnd, SocketCanTransport, Transport};

/// Where [`ManusDriver`] reports its events (default: `manus: ...` lines on stderr).
pub type Notifier = Box<dyn FnMut(&Event) + Send>;

fn stderr_notifier() -> Notifier {
    Box::new(|e| {
        use std::io::Write;
        let _ = writeln!(std::io::stderr().lock(), "manus: {e}");
    })
}

pub(super) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The emulator and the driver in simulated time, one thread.
pub(super) struct Stepped {
    pub(super) core: Core,
    pub(super) emu: Emulator,
    pub(super) link: Link,
    pub(super) arm_end: MemoryEnd,
    pub(super) now_us: u64,
    pub(super) next_cycle_us: u64,
    pub(super) cycle_us: u64,
}

impl Stepped {
    pub(super) fn advance_to(&mut self, end_us: u64) {
        while self.next_cycle_us <= end_us {
            self.now_us = self.next_cycle_us;
            self.next_cycle_us += self.cycle_us;
            let now = self.now_us;
            for f in self.emu.cycle(now) {
                let _ = self.arm_end.send(&f);
            }
            while let Ok(Some(f)) = self.link.recv(Duration::ZERO, || now) {
                if let Some(reply) = self.core.on_frame(&f, now)
                    && let Err(e) = self.link.send(&reply, now)
                {
                    self.core.transport_error(&e.to_string());
                }
            }
            while let Ok(Some(f)) = self.arm_end.recv(Duration::ZERO) {
                self.emu.receive(&f);
            }
            self.core.poll(now);
        }
        self.now_us = self.now_us.max(end_us);
        self.core.poll(self.now_us);
        if let Some(e) = self.link.log_error.take() {
            self.core.transport_error(&e);
        }
    }
}

/// Wall-clock time for the threaded driver: µs since start for the core, Unix µs for the log.
#[derive(Debug, Clone, Copy)]
pub(super) struct Clock {
    start: Instant,
    unix_start_us: u64,
}

impl Clock {
    fn new() -> Clock {
        let unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        Clock {
            start: Instant::now(),
            unix_start_us: unix,
        }
    }
    pub(super) fn us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }
    fn unix_us(&self) -> u64 {
        self.unix_start_us + self.us()
    }
}

pub(super) struct Threaded {
    pub(super) core: Arc<Mutex<Core>>,
    pub(super) quit: Arc<AtomicBool>,
    pub(super) bus: Option<std::thread::JoinHandle<()>>,
    pub(super) emu: Option<(Arc<Mutex<Emulator>>, std::thread::JoinHandle<()>)>,
    pub(super) clock: Clock,
}

pub(super) enum Inner {
    Stepped(Box<Stepped>),
    Threaded(Threaded),
}

fn open_log(
    path: Option<&std::path::Path>,
    iface: &str,
) -> Result<Option<CandumpWriter>, ManusError> {
    path.map(|p| {
        CandumpWriter::create(p, iface).map_err(|error| ManusError::Log {
            path: p.to_path_buf(),
            error,
        })
    })
    .transpose()
}

/// Interface name the emulator's frames carry in candump logs.
pub const EMULATOR_IFACE: &str = "emu0";

impl ManusDriver {
    /// The emulator on a memory bus, in simulated time: deterministic, no threads.
    pub fn emulated(
        cfg: ManusConfig,
        emu: EmulatorConfig,
        log: Option<&std::path::Path>,
    ) -> Result<ManusDriver, ManusError> {
        cfg.validate()?;
        let cycle_us = (emu.cycle_s * 1e6).round().max(1.0) as u64;
        let (driver_end, arm_end) = MemoryBus::pair();
        let link = Link::new(Box::new(driver_end), open_log(log, EMULATOR_IFACE)?);
        Ok(ManusDriver {
            inner: Inner::Stepped(Box::new(Stepped {
                core: Core::new(cfg),
                emu: Emulator::new(emu),
                link,
                arm_end,
                now_us: 0,
                next_cycle_us: 0,
                cycle_us,
            })),
            notifier: Arc::new(Mutex::new(stderr_notifier())),
            shut: false,
        })
    }

    /// The emulator on a memory bus, paced by the wall clock (two threads).
    pub fn emulated_realtime(
        cfg: ManusConfig,
        emu: EmulatorConfig,
        log: Option<&std::path::Path>,
    ) -> Result<ManusDriver, ManusError> {
        cfg.validate()?;
        let (driver_end, arm_end) = MemoryBus::pair();
        let log = open_log(log, EMULATOR_IFACE)?;
        let mut d = ManusDriver::threaded(cfg, Box::new(driver_end), log)?;
        let emu = Arc::new(Mutex::new(Emulator::new(emu)));
        if let Inner::Threaded(t) = &mut d.inner {
            let h = emulator::spawn_realtime(emu.clone(), arm_end, t.quit.clone()).map_err(
                |error| ManusError::Thread {
                    thread: "manus-emulator",
                    error,
                },
            )?;
            t.emu = Some((emu, h));
        }
        Ok(d)
    }

    /// A SocketCAN interface (250 kbit/s set by the user), in wall time.
    pub fn socketcan(
        cfg: ManusConfig,
        iface: &str,
        log: Option<&std::path::Path>,
    ) -> Result<ManusDriver, ManusError> {
        cfg.validate()?;
        let t = SocketCanTransport::open(iface)?;
        let log = open_log(log, iface)?;
        ManusDriver::threaded(cfg, Box::new(t), log)
    }

    /// Any transport, serviced by a thread in wall time.
    pub fn threaded(
        cfg: ManusConfig,
        transport: Box<dyn Transport>,
        log: Option<CandumpWriter>,
    ) -> Result<ManusDriver, ManusError> {
        let core = Arc::new(Mutex::new(Core::new(cfg)));
        let quit = Arc::new(AtomicBool::new(false));
        let notifier = Arc::new(Mutex::new(stderr_notifier()));
        let clock = Clock::new();
        let mut link = Link::new(transport, log);
        let (c, q, n) = (core.clone(), quit.clone(), notifier.clone());
        let bus = std::thread::Builder::new()
            .name("manus-bus".into())
            .spawn(move || {
                while !q.load(Ordering::Relaxed) {
                    let got = link.recv(Duration::from_millis(2), || clock.unix_us());
                    let now = clock.us();
                    let failed = got.is_err();
                    let events = {
                        let mut core = lock(&c);
                        match got {
                            Ok(Some(f)) => {
                                if let Some(reply) = core.on_frame(&f, now)
                                    && let Err(e) = link.send(&reply, clock.unix_us())
                                {
                                    core.transport_error(&e.to_string());
                                }
                            }
                            Ok(None) => {}
                            Err(e) => core.transport_error(&e.to_string()),
                        }
                        if let Some(e) = link.log_error.take() {
                            core.transport_error(&e);
                        }
                        core.poll(now);
                        core.take_new_events()
                    };
                    if !events.is_empty() {
                        let mut notify = lock(&n);
                        for e in &events {
                            notify(e);
                        }
                    }
                    if failed {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                }
                link.flush();
            })
            .map_err(|error| ManusError::Thread {
                thread: "manus-bus",
                error,
            })?;
        Ok(ManusDriver {
            inner: Inner::Threaded(Threaded {
                core,
                quit,
                bus: Some(bus),
                emu: None,
                clock,
            }),
            notifier,
            shut: false,
        })
    }
}
