//! `culturesim loop`: the closed loop of perception → stimulation → activity → action.
//!
//! Camera → perception (which pads) → engine (the culture, stimulated there) → dish states →
//! backend (notch, detector, activation, decoder) → arm → camera, continuously. Each part runs
//! at its own rate on one simulated clock of 1 ms steps: the engine in batches of
//! `loop.batch_ms` steps, the camera every 1/`camera.fps` s, the decoder every
//! `control.period_s`, the arm for one control period per command. A frame's decision takes
//! effect from the start of the next batch; each side's stimulus waveform starts afresh when
//! that side turns on.
//!
//! **Real time** (the default): the batch covering steps [b, b + n) runs once the wall clock
//! has reached b + n ms since the start (its dish states "have arrived", as from a DAQ), so
//! simulated time advances with the wall clock. Its lag is how late it finished after that;
//! it missed its deadline when it finished after the next batch was due (lag > n ms).
//! **`--fast`**: no waiting; the same logic and, for one seed, the same results.
//!
//! Latencies are on the loop's clock (the wall clock since the start in real time, simulated
//! time with `--fast`): camera frame → stimulation onset is from a frame's capture to the
//! start of the first batch that carries the stimulation it decided (frames that change
//! nothing are not counted); spike → command is from a detected spike (the end of its step) to
//! the command it contributed to being sent to the arm, over the spikes of each decoder period
//! that ended in a command.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::Serialize;

use crate::analysis::{BurstSummary, EvokedGroup};
use crate::backend::BackendSummary;
use crate::camera::{self, Perceived, Perception};
use crate::drivers::ArmOptions;
use crate::io::lsl::stim::{StimInlet, StimSummary};
use crate::io::record::Sink;
use crate::scene::{ArmDriver, LoadedScene, PadSet};
use crate::session::{
    ArmRecord, Chain, Histogram, Latency, Pacer, Realtime, Rig, RigOptions, SessionError, Stats,
};
use crate::stimulus::{ScheduledEpoch, Waveform};

/// How to run the loop.
#[derive(Default)]
pub struct LoopOptions {
    /// Use this culture file instead of building the scene's culture.
    pub culture: Option<PathBuf>,
    /// Override `loop.duration_s`.
    pub duration_s: Option<f64>,
    /// As fast as possible instead of paced by the wall clock.
    pub fast: bool,
    /// Override the scene's `arm.driver`.
    pub arm: Option<ArmDriver>,
    pub arm_options: ArmOptions,
    /// `sim`, `dir:PATH` or `v4l:DEVICE`; the scene's `camera.source` when absent.
    pub camera: Option<String>,
    /// Where the messages go (an MCAP recording, the live server).
    pub sinks: Vec<Box<dyn Sink>>,
    /// Raised to stop early (Ctrl-C).
    pub stop: Option<Arc<AtomicBool>>,
    /// Write the plots (the backend's four, the burst figures, and `tracking`) into this folder.
    pub plots: Option<PathBuf>,
    /// Write every neuron spike here (`t_ms,neuron`).
    pub spikes: Option<PathBuf>,
    /// Write the extracellular signal as an Open Ephys binary recording in this folder.
    pub openephys: Option<PathBuf>,
    /// Write the extracellular recording's ground truth to this JSON file.
    pub ground_truth: Option<PathBuf>,
    /// Run as one culture of a shared GPU batch (a sweep's `gpu_batch`).
    pub gpu_batch: Option<crate::engine::gpu::lanes::Ticket>,
    /// Publish the loop on LSL under this name (`--lsl`).
    pub lsl: Option<String>,
    /// Take stimulation commands from the LSL stream of this name (`--lsl-stim`).
    pub lsl_stim: Option<String>,
    /// Write the culture with its weights at the end (the learned ones under STDP) to this
    /// culture file (`--save-culture`).
    pub save_culture: Option<PathBuf>,
}

/// Most stimulation intervals kept for the plots' shading (bounded memory).
const MAX_INTERVALS: usize = 10_000;

#[derive(Debug, Clone, Serialize)]
pub struct Latencies {
    pub frame_to_stimulation: Latency,
    pub spike_to_command: Latency,
}

/// The summary JSON of `loop` (key names are a contract, see the README).
#[derive(Debug, Clone, Serialize)]
pub struct LoopSummary {
    pub engine: String,
    pub adapter: String,
    pub arm: String,
    pub camera: String,
    pub neurons: usize,
    pub synapses: usize,
    /// The seed of the run's random draws (noise): the culture's, or `--seed` with `--culture`.
    pub seed: u64,
    /// The seed the culture was built with.
    pub culture_seed: u64,
    /// `"realtime"` or `"fast"`.
    pub mode: String,
    /// Steps, rates, faults, raster drops, timing.
    #[serde(flatten)]
    pub stats: Stats,
    pub frames: u64,
    /// Fraction of the frames that stimulated the left / right pads.
    pub stimulated_left_fraction: f64,
    pub stimulated_right_fraction: f64,
    pub realtime: Realtime,
    pub latency_ms: Latencies,
    pub target_azimuth_deg: f64,
    /// Azimuth the gripper camera looks along at the end, degrees.
    pub final_camera_azimuth_deg: f64,
    /// Target azimuth minus camera azimuth at the end, wrapped to (−180, 180], degrees.
    pub tracking_error_deg: f64,
    /// The camera azimuth at every decoder instant, `[t_s, degrees]`.
    pub camera_azimuth_deg: Vec<(f64, f64)>,
    /// The arm's latched fault at the end (a real arm's error status, a lost link), if any: the
    /// arm refused to move from then on.
    pub arm_fault: Option<String>,
    pub interrupted: bool,
    #[serde(flatten)]
    pub backend: BackendSummary,
    #[serde(flatten)]
    pub arm_record: ArmRecord,
    /// Electrode- and neuron-level bursts over the loop.
    pub bursts: BurstSummary,
    /// Responses to the pulses perception switched on, per pad set (absent without pulses).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub evoked: Vec<EvokedGroup>,
    /// The LSL stimulation inlet's commands and latencies (`--lsl-stim`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lsl_stimulation: Option<StimSummary>,
}

/// What perception has switched on, and since when: the sides of the array (left, right
/// pads), which are on, each one's onset (its waveform starts afresh), the pads stimulated now,
/// and the intervals of stimulation so far (for the plots' shading).
pub(super) struct Stimulation {
    sides: [Vec<usize>; 2],
    on: [bool; 2],
    onset: [u64; 2],
    /// The pads stimulated now (changes only with a frame's decision).
    pub(super) pads: Vec<usize>,
    pub(super) intervals: Vec<ScheduledEpoch>,
    /// The interval in force: its start step and the sides on.
    open: Option<(u64, [bool; 2])>,
}

impl Stimulation {
    pub(super) fn new(sides: [Vec<usize>; 2]) -> Stimulation {
        Stimulation {
            sides,
            on: [false; 2],
            onset: [0; 2],
            pads: Vec::new(),
            intervals: Vec::new(),
            open: None,
        }
    }

    /// The pads of the sides `on`.
    fn pads_of(&self, on: [bool; 2]) -> Vec<usize> {
        (0..2)
            .filter(|&s| on[s])
            .flat_map(|s| self.sides[s].iter().copied())
            .collect()
    }

    /// A frame wants the sides `want` on from step `at`; whether that changes the stimulation.
    fn decide(&mut self, want: [bool; 2], at: u64) -> bool {
        for ((onset, &w), &was) in self.onset.iter_mut().zip(&want).zip(&self.on) {
            if w && !was {
                *onset = at;
            }
        }
        let changed = want != self.on;
        if changed {
            self.pads = self.pads_of(want);
            self.close(at);
            self.open = Some((at, want));
        }
        self.on = want;
        changed
    }

    /// Close the interval in force (if any) at step `end`.
    pub(super) fn close(&mut self, end: u64) {
        if let Some((start, on)) = self.open.take()
            && end > start
            && (on[0] || on[1])
            && self.intervals.len() < MAX_INTERVALS
        {
            let label = match on {
                [true, true] => "both",
                [true, false] => "left",
                _ => "right",
            };
            self.intervals.push(ScheduledEpoch {
                start,
                end,
                pads: self.pads_of(on),
                label: label.to_string(),
            });
        }
    }

    /// Each pad's stimulus over steps `b0 .. b0 + n` into `amps` (`n × pads`).
    pub(super) fn fill(
        &self,
        waveform: &Waveform,
        b0: u64,
        n: u64,
        pads: usize,
        amps: &mut Vec<f32>,
    ) {
        amps.clear();
        amps.resize(n as usize * pads, 0.0);
        for s in (0..2).filter(|&s| self.on[s]) {
            for k in 0..n {
                let a = waveform.at(b0 + k - self.onset[s]);
                if a != 0.0 {
                    for &p in &self.sides[s] {
                        amps[k as usize * pads + p] = a;
                    }
                }
            }
        }
    }
}

/// The camera's frames: when the next is due, how many were taken and how many asked for each
/// side.
pub(super) struct Frames {
    pub(super) camera: Box<dyn camera::Camera>,
    pub(super) perception: Perception,
    pub(super) period_s: f64,
    pub(super) next: u64,
    pub(super) taken: u64,
    pub(super) stimulating: [u64; 2],
}

/// The loop's clocks: its latencies, and the camera's azimuth at each decoder instant.
#[derive(Default)]
pub(super) struct Timing {
    /// A frame whose decision changed the stimulation, waiting for its onset: capture time, ms.
    pending_change: Option<f64>,
    frame_to_stimulation: Histogram,
    spike_to_command: Histogram,
    /// Detected spikes since the last decoder instant, by the loop-clock time they happened.
    spikes_since: Vec<(f64, u64)>,
    pub(super) camera_az: Vec<(f64, f64)>,
}

impl Timing {
    /// Record one step's detected spikes and, at a decoder instant, the command's latency.
    fn step(&mut self, ev: &crate::session::StepEvent, pacer: &Pacer) {
        let n_sp = ev.detected.len() as u64;
        if n_sp > 0 {
            // The spike happened at the end of step t, on the loop's clock.
            self.spikes_since.push(((ev.t + 1) as f64, n_sp));
        }
        if let Some((d, arm)) = &ev.decision {
            self.camera_az.push((d.t_s, arm.camera_azimuth_deg()));
            if d.command.is_some() {
                let sent = pacer.clock_ms((ev.t + 1) as f64);
                for &(at, c) in &self.spikes_since {
                    // In real time a spike "happened" when its step was due on the wall clock:
                    // the loop's start plus its simulated time.
                    self.spike_to_command.add(sent - at, c);
                }
            }
            self.spikes_since.clear();
        }
    }
}

/// The loop's length in steps, from `--duration` or `loop.duration_s`.
pub(super) fn total_steps(duration_s: f64) -> Result<u64, SessionError> {
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        return Err(SessionError::Invalid(format!(
            "--duration {duration_s}: must be a positive number of seconds"
        )));
    }
    match (duration_s * 1000.0).round() as u64 {
        0 => Err(SessionError::Invalid(format!(
            "--duration {duration_s}: shorter than one 1 ms step: give 0.001 s or more"
        ))),
        n => Ok(n),
    }
}

/// The frames due by the start of the batch at `b0` (simulated time): each is captured,
/// perceived and recorded, and the latest one decides the stimulation. The stop flag is
/// honoured per frame: a batch may have many frames due.
pub(super) fn take_frames(
    f: &mut Frames,
    b0: u64,
    chain: &mut Chain,
    stim: &mut Stimulation,
    timing: &mut Timing,
    pacer: &Pacer,
) -> Result<(), SessionError> {
    while !pacer.stopped() && f.next as f64 * f.period_s * 1000.0 <= b0 as f64 {
        let t_frame = f.next as f64 * f.period_s;
        f.next += 1;
        let frame = f.camera.capture(t_frame, &chain.arm_state())?;
        let captured = pacer.clock_ms(t_frame * 1000.0);
        let p: Perceived = f.perception.perceive(&frame.image);
        f.taken += 1;
        f.stimulating[0] += p.left as u64;
        f.stimulating[1] += p.right as u64;
        chain.outputs().frame(&frame, t_frame, &p)?;
        if stim.decide([p.left, p.right], b0) {
            timing.pending_change = Some(captured);
        }
    }
    Ok(())
}

/// Run the batches until `total` steps or a stop: frames, the wait for the wall clock, the
/// stimulus (perception's, and the LSL inlet's commands), the engine and the chain. The steps
/// done.
#[allow(clippy::too_many_arguments, reason = "the loop's parts, each its own")]
fn run_batches(
    rig: &mut Rig,
    frames: &mut Frames,
    stim: &mut Stimulation,
    timing: &mut Timing,
    pacer: &mut Pacer,
    total: u64,
    batch: u64,
    mut stim_in: Option<&mut StimInlet>,
    notice: &mut dyn FnMut(&str),
) -> Result<u64, SessionError> {
    let waveform = rig.stimulus.waveform.clone();
    let pads = rig.pads();
    let mut amps: Vec<f32> = Vec::new();
    let mut done = 0u64;
    while done < total && !pacer.stopped() {
        let (b0, n) = (done, batch.min(total - done));
        take_frames(frames, b0, &mut rig.chain, stim, timing, pacer)?;
        // Real time: wait until this batch's last step has happened on the wall clock.
        pacer.wait_until_step(b0 + n);
        // Commands that arrived by now act in this batch.
        if let Some(s) = stim_in.as_deref_mut() {
            s.poll(b0, notice)?;
        }
        if let Some(captured) = timing.pending_change.take() {
            timing
                .frame_to_stimulation
                .add(pacer.clock_ms(b0 as f64) - captured, 1);
        }
        stim.fill(&waveform, b0, n, pads, &mut amps);
        if let Some(s) = stim_in.as_deref_mut() {
            s.overlay(b0, n, pads, &mut amps);
        }
        let pads_now = stim.pads.as_slice();
        rig.advance(&amps, n as usize, &|_| pads_now, &mut |ev| {
            timing.step(ev, pacer)
        })?;
        if let Some(s) = stim_in.as_deref_mut() {
            s.delivered(b0, n)?;
        }
        done += n;
        pacer.batch_done(b0, n);
    }
    Ok(done)
}

/// Run the closed loop.
pub fn run_loop(
    loaded: &LoadedScene,
    opts: LoopOptions,
    notice: &mut dyn FnMut(&str),
) -> Result<LoopSummary, SessionError> {
    let scene = &loaded.scene;
    let duration_s = opts.duration_s.unwrap_or(scene.closed_loop.duration_s);
    let total = total_steps(duration_s)?;
    for late in scene.pharmacology.late_applications(duration_s) {
        notice(&late);
    }
    if scene.training.is_some() {
        notice(
            "training: `loop` runs the camera's stimulation; [training] runs in `run` and Python",
        );
    }
    let camera = camera::open(&scene.camera, opts.camera.as_deref())?;
    let mut arm_options = opts.arm_options.clone();
    arm_options.realtime = !opts.fast;
    let mut rig = Rig::open(
        loaded,
        RigOptions {
            culture: opts.culture.clone(),
            arm: opts.arm,
            arm_options,
            lvm: None,
            spikes: opts.spikes.clone(),
            openephys: opts.openephys.clone(),
            ground_truth: opts.ground_truth.clone(),
            sinks: opts.sinks,
            plots: opts.plots.is_some(),
            stop: opts.stop.clone(),
            gpu_batch: opts.gpu_batch,
            ..Default::default()
        },
        notice,
    )?;
    notice(&format!(
        "loop: {}, {} arm, {}",
        camera.describe(),
        rig.arm.name(),
        if opts.fast {
            "as fast as possible"
        } else {
            "paced by the wall clock"
        }
    ));
    // The stimulus waveform only: perception decides where and when.
    let array = &rig.culture.array;
    let mut stim = Stimulation::new([
        array.pads(&PadSet::Named("left".into()), "left")?,
        array.pads(&PadSet::Named("right".into()), "right")?,
    ]);
    let mut frames = Frames {
        camera,
        perception: Perception::new(&scene.perception),
        period_s: 1.0 / scene.camera.fps,
        next: 0,
        taken: 0,
        stimulating: [0; 2],
    };
    let mut timing = Timing::default();
    let markers = match &opts.lsl {
        Some(name) => {
            let m = rig.publish_lsl(name, loaded)?;
            notice(&format!(
                "lsl: publishing {name} (signal), {name}-markers, {name}-commands"
            ));
            Some(m)
        }
        None => None,
    };
    let mut stim_in = match &opts.lsl_stim {
        Some(name) => {
            let s = StimInlet::open(
                name,
                scene.lsl.timeout_s,
                &rig.culture.array,
                scene.stimulus.amplitude_mv,
                scene.stimulus.pulse_width_ms.round().max(1.0) as u32,
                markers,
            )?;
            notice(&format!(
                "lsl-stim: stimulation commands from {name}{}",
                if opts.lsl.is_some() {
                    ""
                } else {
                    " (no --lsl: commands are not answered on a marker stream, only logged)"
                }
            ));
            Some(s)
        }
        None => None,
    };
    let mut pacer = Pacer::start(!opts.fast, opts.stop.clone());
    let batch = scene.closed_loop.batch_ms as u64;
    let result = run_batches(
        &mut rig,
        &mut frames,
        &mut stim,
        &mut timing,
        &mut pacer,
        total,
        batch,
        stim_in.as_mut(),
        notice,
    );
    let wall = pacer.wall_seconds();
    // The culture as it ends (learned weights), complete or interrupted.
    let saved = match (&result, &opts.save_culture) {
        (Ok(_), Some(path)) => rig.save_culture(path),
        _ => Ok(()),
    };
    // Whatever happened, the arm stops and the outputs are finished.
    let (end, finished) = rig.finish();
    let done = result?;
    saved?;
    finished?;
    stim.close(done);
    let interrupted = done < total;
    let final_az = end.chain.final_arm.camera_azimuth_deg();
    let target = scene.camera.target_azimuth_deg;
    let stats = end.stats(wall);
    if let (Some(dir), Some(data)) = (&opts.plots, &end.chain.plot) {
        let secs = done as f64 / 1000.0;
        crate::io::plot::session::write_plots(
            dir,
            data,
            &end.chain.summary,
            &end.chain.analysis,
            &stim.intervals,
            secs,
        )?;
        crate::io::plot::session::tracking(dir, &timing.camera_az, target, secs, &stim.intervals)?;
    }
    Ok(LoopSummary {
        engine: end.engine.kind().to_string(),
        adapter: end.engine.adapter(),
        arm: end.arm.name().to_string(),
        camera: frames.camera.describe(),
        neurons: end.net.neurons(),
        synapses: end.net.synapses(),
        seed: end.net.seed,
        culture_seed: end.culture.seed,
        mode: if opts.fast { "fast" } else { "realtime" }.to_string(),
        stats,
        frames: frames.taken,
        stimulated_left_fraction: frames.stimulating[0] as f64 / frames.taken.max(1) as f64,
        stimulated_right_fraction: frames.stimulating[1] as f64 / frames.taken.max(1) as f64,
        realtime: pacer.report(done),
        latency_ms: Latencies {
            frame_to_stimulation: timing.frame_to_stimulation.latency(),
            spike_to_command: timing.spike_to_command.latency(),
        },
        target_azimuth_deg: target,
        final_camera_azimuth_deg: final_az,
        tracking_error_deg: camera::wrap_deg(target - final_az),
        camera_azimuth_deg: timing.camera_az,
        arm_fault: end.chain.arm_fault,
        interrupted,
        bursts: end.chain.analysis.summary(),
        evoked: end.chain.analysis.evoked(),
        backend: end.chain.summary,
        arm_record: end.chain.arm,
        lsl_stimulation: stim_in.map(|s| s.summary()),
    })
}
