//! Outputs and counts: the one per-step output path every command uses (the LVM spool, then
//! every [`Sink`] — MCAP recording, live view — in one order: stimulation, dish state, spikes,
//! decision; and the neurons' spike train, [`super::spikes`]), and [`RunStats`], the engine's
//! counts that feed every summary.
//!
//! Memory stays bounded: each dish state goes to a spool file beside the LVM (raw f64 rows),
//! and each change of a pad's stimulus to the LVM's stimulation record ([`super::stimrecord`]).
//! When the session ends — at its duration, early when the stop flag is raised, or on an error —
//! the LVM is written from the spool with the true number of samples in its header, to a
//! temporary name renamed into place, and the spool is removed; an interrupted run therefore
//! leaves a valid, complete LVM of what was simulated.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::PathBuf;

use serde::Serialize;

use super::SessionError;
use super::pacing::realtime_factor;
use super::spikes::SpikeWriter;
use super::stimrecord::StimWriter;
use crate::backend::Decision;
use crate::camera::{Frame, Perceived};
use crate::drivers::arm::ArmState;
use crate::engine::BatchOutput;
use crate::io::lvm::{LvmWriteError, LvmWriteOptions, LvmWriter};
use crate::io::record::Sink;

/// The engine's counts over a session.
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    pub steps: u64,
    pub spikes: u64,
    pub spikes_exc: u64,
    pub faults: u64,
    pub raster_dropped: u64,
}

/// What every summary reports of the simulation (key names are a contract, see the README).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Stats {
    pub steps: u64,
    pub bio_seconds: f64,
    pub wall_seconds: f64,
    pub realtime_factor: f64,
    pub spikes_total: u64,
    pub mean_rate_hz: f64,
    pub rate_exc_hz: f64,
    pub rate_inh_hz: f64,
    /// Neurons whose state left the finite range and were reset (a session with faults exits 1).
    pub faults: u64,
    /// Raster entries that did not fit the raster buffer (the counts stay exact; the
    /// excitatory/inhibitory split and per-epoch rates miss them).
    pub raster_dropped: u64,
}

impl RunStats {
    /// Count a batch; `excitatory[i]` says whether neuron i is excitatory.
    pub fn add_batch(&mut self, out: &BatchOutput, excitatory: &[bool]) {
        self.steps += out.steps as u64;
        self.spikes += out.spikes_total();
        self.faults += out.faults;
        self.raster_dropped += out.raster_dropped;
        self.spikes_exc += out
            .spikes
            .iter()
            .filter(|&&(_, i)| excitatory.get(i as usize).copied().unwrap_or(false))
            .count() as u64;
    }

    /// The summary numbers for a network of `neurons`, `exc` of them excitatory.
    pub fn report(&self, neurons: usize, exc: usize, wall_seconds: f64) -> Stats {
        let n = neurons as f64;
        let n_exc = exc as f64;
        let bio = (self.steps as f64 / 1000.0).max(1e-3);
        Stats {
            steps: self.steps,
            bio_seconds: bio,
            wall_seconds,
            realtime_factor: realtime_factor(bio, wall_seconds),
            spikes_total: self.spikes,
            mean_rate_hz: self.spikes as f64 / (n.max(1.0) * bio),
            rate_exc_hz: self.spikes_exc as f64 / (n_exc.max(1.0) * bio),
            rate_inh_hz: (self.spikes - self.spikes_exc) as f64 / ((n - n_exc).max(1.0) * bio),
            faults: self.faults,
            raster_dropped: self.raster_dropped,
        }
    }
}

/// Where a session's messages go.
#[derive(Default)]
pub struct Outputs {
    spool: Option<Spool>,
    /// The LVM's stimulation record, beside it.
    stim: Option<StimWriter>,
    sinks: Vec<Box<dyn Sink>>,
    /// Every neuron spike (`--spikes`).
    spikes: Option<SpikeWriter>,
}

impl Outputs {
    /// Spool dish states for an LVM file at `lvm` (written at [`Outputs::finish`]) and send
    /// every message to `sinks`.
    pub fn new(
        lvm: Option<LvmTarget>,
        sinks: Vec<Box<dyn Sink>>,
        width: usize,
    ) -> Result<Outputs, SessionError> {
        let (spool, stim) = match lvm {
            Some(t) => {
                // A device or FIFO (`--lvm /dev/null`) has no folder to put a record beside.
                let regular = matches!(
                    crate::files::target(&t.path),
                    crate::files::Target::Regular(_)
                );
                let stim = match regular {
                    true => Some(StimWriter::create(&t.path, &t.channels)?),
                    false => None,
                };
                (Some(Spool::create(t, width)?), stim)
            }
            None => (None, None),
        };
        Ok(Outputs {
            spool,
            stim,
            sinks,
            spikes: None,
        })
    }

    /// Also write every neuron spike ([`Outputs::neuron_spikes`]) to `w`.
    pub fn with_spikes(mut self, w: SpikeWriter) -> Outputs {
        self.spikes = Some(w);
        self
    }

    /// The spike file being written, if any.
    pub fn spike_file(&self) -> Option<&std::path::Path> {
        self.spikes.as_ref().map(SpikeWriter::path)
    }

    /// The neurons that spiked at step `t` (after [`Outputs::step`] of that step's dish state).
    pub fn neuron_spikes(
        &mut self,
        t: u64,
        neurons: impl Iterator<Item = u32>,
    ) -> Result<(), SessionError> {
        match self.spikes.as_mut() {
            Some(w) => w.push(t, neurons),
            None => Ok(()),
        }
    }

    /// Send every message from now on to `sink` as well (a stream opened once the culture is
    /// known: `--lsl`).
    pub fn add_sink(&mut self, sink: Box<dyn Sink>) {
        self.sinks.push(sink);
    }

    /// Dish state `t` and what it produced, at `t_s` (the end of its step); `rows`: its samples
    /// (to the LVM file), `row` the step's one row (to the recording and the live view);
    /// `stim`: each pad's stimulus at that step, `stim_pads` the pads stimulated.
    #[allow(
        clippy::too_many_arguments,
        reason = "one step's messages, each its own argument"
    )]
    pub fn step(
        &mut self,
        t: u64,
        t_s: f64,
        rows: &[f64],
        row: &[f64],
        stim: &[f32],
        stim_pads: &[usize],
        detected: &[usize],
        decision: Option<(&Decision, &ArmState)>,
    ) -> Result<(), SessionError> {
        if let Some(sp) = self.spool.as_mut() {
            sp.push(rows)?;
        }
        if let Some(w) = self.stim.as_mut() {
            w.push(t, stim)?;
        }
        for sink in self.sinks.iter_mut() {
            sink.samples(t, rows, stim)?;
            sink.stimulation(t_s, stim_pads)?;
            sink.dish_state(t_s, row)?;
            for &c in detected {
                sink.spike(t_s, c)?;
            }
            if let Some((d, arm)) = decision {
                sink.decision(d.t_s, &d.v, d.command, arm)?;
            }
        }
        Ok(())
    }

    /// Network bursts, to every sink (`/bursts`).
    pub fn bursts(&mut self, bursts: &[crate::analysis::BurstEvent]) -> Result<(), SessionError> {
        for sink in self.sinks.iter_mut() {
            for b in bursts {
                sink.burst(b)?;
            }
        }
        Ok(())
    }

    /// A camera frame and what perception made of it (closed loop).
    pub fn frame(&mut self, frame: &Frame, t_s: f64, p: &Perceived) -> Result<(), SessionError> {
        for sink in self.sinks.iter_mut() {
            sink.camera_frame(frame)?;
            sink.perception(t_s, p)?;
        }
        Ok(())
    }

    /// Finish every output (all of them, whatever fails); the first error.
    pub fn finish(self) -> Result<(), SessionError> {
        let mut result = Ok(());
        if let Some(sp) = self.spool {
            result = sp.finish();
        }
        if let Some(w) = self.stim {
            result = result.and(w.finish());
        }
        if let Some(w) = self.spikes {
            result = result.and(w.finish());
        }
        for sink in self.sinks {
            if let Err(e) = sink.finish() {
                result = result.and(Err(e.into()));
            }
        }
        result
    }
}

/// An LVM file to write: its path, channel names and header.
pub struct LvmTarget {
    pub path: PathBuf,
    pub channels: Vec<String>,
    /// Seconds between rows (0.001 for the paper model; 1 / `readout.sample_rate_hz`).
    pub delta_x_s: f64,
    pub options: LvmWriteOptions,
}

/// Pad-voltage rows spooled to disk as little-endian f64, then written as an LVM file. The
/// spool has no name ([`crate::files::spool`]): nothing is left of it however the process
/// ends; `path` is the LVM's, for messages.
struct Spool {
    path: PathBuf,
    out: BufWriter<std::fs::File>,
    rows: u64,
    width: usize,
    target: LvmTarget,
}

impl Spool {
    fn create(target: LvmTarget, width: usize) -> Result<Spool, SessionError> {
        let path = target.path.clone();
        let f = crate::files::spool(&path).map_err(|source| SessionError::Io {
            what: "cannot create the spool of",
            path: path.clone(),
            source,
        })?;
        Ok(Spool {
            path,
            out: BufWriter::with_capacity(1 << 20, f),
            rows: 0,
            width,
            target,
        })
    }

    fn push(&mut self, row: &[f64]) -> Result<(), SessionError> {
        let io = |source| SessionError::Io {
            what: "cannot write",
            path: self.path.clone(),
            source,
        };
        for v in row {
            self.out.write_all(&v.to_le_bytes()).map_err(io)?;
        }
        self.rows += (row.len() / self.width.max(1)) as u64;
        Ok(())
    }

    /// Write the LVM file from the spool (atomically); the spool goes with its handle.
    fn finish(self) -> Result<(), SessionError> {
        let (rows, width, lvm) = (self.rows, self.width, &self.target.path);
        let mut spool = match self.out.into_inner() {
            Ok(f) => f,
            Err(e) => {
                return Err(SessionError::LvmWrite {
                    lvm: lvm.clone(),
                    kept: None,
                    source: e.into_error().into(),
                });
            }
        };
        let written = std::io::Seek::rewind(&mut spool)
            .map_err(LvmWriteError::from)
            .and_then(|()| {
                crate::files::write_atomically(lvm, |out| -> Result<(), LvmWriteError> {
                    let t = &self.target;
                    let mut w = LvmWriter::new(out, &t.channels, t.delta_x_s, rows, &t.options)?;
                    let mut r = BufReader::with_capacity(1 << 20, &spool);
                    let mut bytes = vec![0u8; 8 * width];
                    let mut row = vec![0f64; width];
                    for _ in 0..rows {
                        r.read_exact(&mut bytes)?;
                        for (v, b) in row.iter_mut().zip(bytes.chunks_exact(8)) {
                            *v = f64::from_le_bytes(b.try_into().unwrap_or([0; 8]));
                        }
                        w.write_row(&row)?;
                    }
                    w.finish()?;
                    Ok(())
                })
            });
        if let Err(source) = written {
            return Err(SessionError::LvmWrite {
                lvm: lvm.clone(),
                kept: keep_spool(&mut spool, lvm),
                source,
            });
        }
        Ok(())
    }
}

/// The pad voltages of an LVM that could not be written, copied from its (nameless) spool to
/// `NAME.rows` beside it (raw little-endian f64, one row per dish state) so that they are not
/// lost; the path, if that worked.
fn keep_spool(spool: &mut std::fs::File, lvm: &std::path::Path) -> Option<PathBuf> {
    let kept = lvm.with_extension("rows");
    let copied = std::io::Seek::rewind(spool).and_then(|()| {
        let mut to = std::fs::File::create(&kept)?;
        std::io::copy(spool, &mut to)?;
        to.sync_all()
    });
    match copied {
        Ok(()) => Some(kept),
        Err(_) => {
            let _ = std::fs::remove_file(&kept);
            None
        }
    }
}
