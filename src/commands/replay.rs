//! `culturesim replay`: an LVM recording played through the backend as if it came from a
//! culture — channels matched to the scene's electrodes by name, one row per dish state, paced
//! 1 ms per row with `realtime` — on the same [`Chain`] (backend, simulated arm, outputs) as a
//! live run. The scene's schedule says what was stimulated when (a recording does not), for
//! artefact blanking and subtraction as in the live run.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::analysis::{BurstSummary, BurstTracker, EvokedGroup, TrackerSetup};
use crate::backend::{Backend, BackendSummary};
use crate::io::lvm::LvmReader;
use crate::io::record::{Recorder, Sink};
use crate::scene::{ArmDriver, LoadedScene};
use crate::session::stimrecord::{self, StimRecord};
use crate::session::{ArmRecord, Chain, Outputs, Pacer, PlotData, SessionError};
use crate::stimulus::{ScheduledEpoch, Stimulus};

/// What to replay.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// Pace the dish states to the wall clock.
    pub realtime: bool,
    /// Raised to stop early (Ctrl-C).
    pub stop: Option<Arc<AtomicBool>>,
    /// Write the plots into this folder.
    pub plots: Option<PathBuf>,
    /// Record every message to this MCAP file.
    pub record: Option<PathBuf>,
    /// The user named a scene: without a stimulation record beside the recording, its schedule
    /// says what was stimulated when.
    pub scene_given: bool,
}

/// What was stimulated when, for artefact blanking and subtraction.
enum Stimulation {
    /// The recording's own stimulation record.
    Record(StimRecord),
    /// The scene's schedule (no record, a scene given).
    Scene(Box<Stimulus>),
    /// Nothing known: no blanking, no subtraction.
    None(usize),
}

impl Stimulation {
    /// Step `k`'s stimulus per electrode into `amps`; the pads stimulated.
    fn fill(&mut self, k: u64, amps: &mut Vec<f32>) -> &[usize] {
        match self {
            Stimulation::Record(r) => {
                let (a, pads) = r.at(k);
                amps.clear();
                amps.extend_from_slice(a);
                pads
            }
            Stimulation::Scene(s) => {
                s.fill(k, 1, amps);
                s.epoch_at(k).map_or(&[], |e| e.pads.as_slice())
            }
            Stimulation::None(n) => {
                amps.clear();
                amps.resize(*n, 0.0);
                &[]
            }
        }
    }
}

/// The stimulated intervals for the plots' shading: a pad set held with gaps under
/// [`Shading::MERGE_MS`] (between pulses) is one interval, labelled `left`/`right` when it is
/// that half; at most [`Shading::MAX`] kept.
struct Shading {
    done: Vec<ScheduledEpoch>,
    /// The interval open now: start, last stimulated step, pads.
    open: Option<(u64, u64, Vec<usize>)>,
    halves: [Vec<usize>; 2],
    names: Vec<String>,
}

impl Shading {
    const MERGE_MS: u64 = 500;
    const MAX: usize = 10_000;

    fn new(
        array: &crate::culture::ElectrodeArray,
        names: &[String],
    ) -> Result<Shading, SessionError> {
        let half = |n: &str| array.pads(&crate::scene::PadSet::Named(n.into()), "plots");
        Ok(Shading {
            done: Vec::new(),
            open: None,
            halves: [half("left")?, half("right")?],
            names: names.to_vec(),
        })
    }

    fn push(&mut self, k: u64, pads: &[usize]) {
        if pads.is_empty() {
            return;
        }
        match &mut self.open {
            Some((_, last, p)) if p.as_slice() == pads && k - *last <= Self::MERGE_MS => *last = k,
            _ => {
                self.close();
                self.open = Some((k, k, pads.to_vec()));
            }
        }
    }

    fn close(&mut self) {
        if let Some((start, last, pads)) = self.open.take()
            && self.done.len() < Self::MAX
        {
            let label = if pads == self.halves[0] {
                "left".to_string()
            } else if pads == self.halves[1] {
                "right".to_string()
            } else {
                let names: Vec<&str> = pads.iter().map(|&p| self.names[p].as_str()).collect();
                names.join(",")
            };
            self.done.push(ScheduledEpoch {
                start,
                end: last + 1,
                pads,
                label,
            });
        }
    }

    fn finish(mut self) -> Vec<ScheduledEpoch> {
        self.close();
        self.done
    }
}

/// The recording's stimulation record when it has one; else the scene's schedule when a scene
/// was given; else none, with a notice.
fn stimulation_of(
    loaded: &LoadedScene,
    array: &crate::culture::ElectrodeArray,
    lvm: &Path,
    names: &[String],
    scene_given: bool,
    notice: &mut dyn FnMut(&str),
) -> Result<Stimulation, SessionError> {
    let record = stimrecord::path_for(lvm);
    if record.exists() {
        notice(&format!(
            "replay: stimulation from {} (the recording's own record)",
            record.display()
        ));
        return Ok(Stimulation::Record(StimRecord::read(&record, names)?));
    }
    if scene_given {
        notice(
            "replay: no stimulation record beside the recording: the scene's schedule says what was stimulated when",
        );
        return Ok(Stimulation::Scene(Box::new(Stimulus::from_scene(
            loaded, array,
        )?)));
    }
    notice(&format!(
        "replay: no stimulation record ({}) and no --scene: replayed as unstimulated (no artefact \
         blanking or subtraction)",
        record.display()
    ));
    Ok(Stimulation::None(names.len()))
}

/// What `replay` reports (key names are a contract, see the README).
#[derive(Debug, Clone, Serialize)]
pub struct ReplaySummary {
    pub source: String,
    pub dish_states: u64,
    pub seconds: f64,
    pub wall_seconds: f64,
    pub realtime: bool,
    pub interrupted: bool,
    #[serde(flatten)]
    pub backend: BackendSummary,
    #[serde(flatten)]
    pub arm: ArmRecord,
    /// Electrode-level bursts (`neurons` is null: a recording has no neurons).
    pub bursts: BurstSummary,
    /// Responses to the recording's pulses (absent without any).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub evoked: Vec<EvokedGroup>,
}

/// Play the recording at `path` through the backend.
pub fn replay(
    loaded: &LoadedScene,
    path: &Path,
    opts: &ReplayOptions,
    notice: &mut dyn FnMut(&str),
) -> Result<ReplaySummary, SessionError> {
    let scene = &loaded.scene;
    let array = crate::culture::array_for(loaded)?;
    let mut reader = LvmReader::open(path)?;
    if (reader.delta_x() - 0.001).abs() > 1e-9 {
        return Err(SessionError::Invalid(format!(
            "{}: Delta_X is {} s; dish states come at 1 kHz (0.001 s)",
            path.display(),
            reader.delta_x()
        )));
    }
    let channels = reader.channels().to_vec();
    let mut index = Vec::with_capacity(array.electrodes.len());
    for e in &array.electrodes {
        match channels.iter().position(|c| *c == e.name) {
            Some(i) => index.push(i),
            None => {
                return Err(SessionError::Invalid(format!(
                    "{}: the recording has no channel `{}` for electrode {} of the array (its \
                     channels: {})",
                    path.display(),
                    e.name,
                    e.name,
                    channels.join(", ")
                )));
            }
        }
    }
    if let Some(extra) = channels
        .iter()
        .find(|c| !array.electrodes.iter().any(|e| &e.name == *c))
    {
        return Err(SessionError::Invalid(format!(
            "{}: the recording's channel `{extra}` is not an electrode of the array",
            path.display()
        )));
    }
    let backend = Backend::new(scene, &array)?;
    let names: Vec<String> = array.electrodes.iter().map(|e| e.name.clone()).collect();
    let mut source = stimulation_of(loaded, &array, path, &names, opts.scene_given, notice)?;
    let mut shading = Shading::new(&array, &names)?;
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let Some(p) = &opts.record {
        sinks.push(Box::new(Recorder::create(p, &names)?));
    }
    let arm = crate::drivers::open_arm(ArmDriver::Sim, scene, &Default::default())?;
    let tracker = BurstTracker::new(TrackerSetup {
        array: &array,
        detect_from_step: scene.detector.window as u64,
        neurons: None,
        raster: false,
    });
    let mut chain = Chain::new(
        backend,
        arm,
        Outputs::new(None, sinks, names.len())?,
        tracker,
    );
    if opts.plots.is_some() {
        chain = chain.with_plots(PlotData::new(&array)?);
    }
    let mut row = Vec::new();
    let mut state = vec![0f64; index.len()];
    let mut amps: Vec<f32> = Vec::new();
    let pacer = Pacer::start(opts.realtime, opts.stop.clone());
    let mut k = 0u64;
    let mut result = Ok(());
    loop {
        match reader.next_row(&mut row) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => {
                result = Err(e.into());
                break;
            }
        }
        if pacer.stopped() {
            break;
        }
        pacer.wait_until_step(k);
        for (s, &i) in state.iter_mut().zip(&index) {
            *s = row[i];
        }
        // The backend's statistics would turn one NaN or infinity into nonsense for the window.
        if let Some(j) = state.iter().position(|v| !v.is_finite()) {
            result = Err(SessionError::Invalid(format!(
                "{}:{}: channel `{}` has {} where a voltage is needed (an empty cell, NaN or \
                 Inf): the backend cannot replay a missing sample",
                path.display(),
                reader.line(),
                array.electrodes[j].name,
                state[j]
            )));
            break;
        }
        let pads = source.fill(k, &mut amps);
        shading.push(k, pads);
        if let Err(e) = chain.push(k, &state, &amps, pads) {
            result = Err(e);
            break;
        }
        k += 1;
    }
    let interrupted = pacer.stopped();
    let (end, finished) = chain.finish();
    result?;
    finished?;
    if let (Some(dir), Some(data)) = (&opts.plots, &end.plot) {
        crate::io::plot::session::write_plots(
            dir,
            data,
            &end.summary,
            &end.analysis,
            &shading.finish(),
            k as f64 / 1000.0,
        )?;
    }
    Ok(ReplaySummary {
        source: path.display().to_string(),
        dish_states: k,
        seconds: k as f64 / 1000.0,
        wall_seconds: pacer.wall_seconds(),
        realtime: opts.realtime,
        interrupted,
        bursts: end.analysis.summary(),
        evoked: end.analysis.evoked(),
        backend: end.summary,
        arm: end.arm,
    })
}
