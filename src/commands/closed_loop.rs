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
use crate::io::record::Sink;
use crate::scene::{ArmDriver, LoadedScene, PadSet};
use crate::session::{
    ArmRecord, Histogram, Latency, Pacer, Realtime, Rig, RigOptions, SessionError, Stats,
};
use crate::stimulus::ScheduledEpoch;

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
    /// Run as one culture of a shared GPU batch (a sweep's `gpu_batch`).
    pub gpu_batch: Option<crate::engine::gpu::lanes::Ticket>,
}

/// Most stimulation intervals kept for the plots' shading (bounded memory).
const MAX_INTERVALS: usize = 10_000;

/// The pads of the sides that are on.
fn stimulated_pads(on: [bool; 2], sides: &[Vec<usize>; 2]) -> Vec<usize> {
    let mut pads = Vec::new();
    for s in 0..2 {
        if on[s] {
            pads.extend_from_slice(&sides[s]);
        }
    }
    pads
}

/// Close the stimulation interval in force (if any) at step `end`.
fn close_interval(
    intervals: &mut Vec<ScheduledEpoch>,
    open: &mut Option<(u64, [bool; 2])>,
    end: u64,
    sides: &[Vec<usize>; 2],
) {
    if let Some((start, on)) = open.take()
        && end > start
        && (on[0] || on[1])
        && intervals.len() < MAX_INTERVALS
    {
        let pads = stimulated_pads(on, sides);
        let label = match on {
            [true, true] => "both",
            [true, false] => "left",
            _ => "right",
        };
        intervals.push(ScheduledEpoch {
            start,
            end,
            pads,
            label: label.to_string(),
        });
    }
}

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
}

/// Run the closed loop.
pub fn run_loop(
    loaded: &LoadedScene,
    opts: LoopOptions,
    notice: &mut dyn FnMut(&str),
) -> Result<LoopSummary, SessionError> {
    let scene = &loaded.scene;
    let duration_s = opts.duration_s.unwrap_or(scene.closed_loop.duration_s);
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        return Err(SessionError::Invalid(format!(
            "--duration {duration_s}: must be a positive number of seconds"
        )));
    }
    let total_steps = (duration_s * 1000.0).round() as u64;
    if total_steps == 0 {
        return Err(SessionError::Invalid(format!(
            "--duration {duration_s}: shorter than one 1 ms step: give 0.001 s or more"
        )));
    }
    for late in scene.pharmacology.late_applications(duration_s) {
        notice(&late);
    }
    let mut cam = camera::open(&scene.camera, opts.camera.as_deref())?;
    let perception = Perception::new(&scene.perception);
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
            sinks: opts.sinks,
            plots: opts.plots.is_some(),
            stop: opts.stop.clone(),
            gpu_batch: opts.gpu_batch,
        },
        notice,
    )?;
    notice(&format!(
        "loop: {}, {} arm, {}",
        cam.describe(),
        rig.arm.name(),
        if opts.fast {
            "as fast as possible"
        } else {
            "paced by the wall clock"
        }
    ));
    // The stimulus waveform only: perception decides where and when.
    let waveform = rig.stimulus.waveform.clone();
    let layout = &rig.culture.array;
    let sides = [
        layout.pads(&PadSet::Named("left".into()), "left")?,
        layout.pads(&PadSet::Named("right".into()), "right")?,
    ];
    let pads = rig.pads();
    let mut intervals: Vec<ScheduledEpoch> = Vec::new();
    let mut open_interval: Option<(u64, [bool; 2])> = None;
    // The pads stimulated now (changes only with a frame's decision).
    let mut stim_pads: Vec<usize> = Vec::new();

    let batch = scene.closed_loop.batch_ms as u64;
    let frame_period_s = 1.0 / scene.camera.fps;
    let mut next_frame = 0u64; // index of the next frame due
    let mut on = [false; 2];
    let mut onset = [0u64; 2];
    let mut frames = 0u64;
    let mut frames_stim = [0u64; 2];
    // A frame whose decision changed the stimulation, waiting for its onset: capture time, ms.
    let mut pending_change: Option<f64> = None;
    let mut frame_lat = Histogram::new();
    let mut spike_lat = Histogram::new();
    // Detected spikes since the last decoder instant, by the loop-clock time they happened.
    let mut spikes_since: Vec<(f64, u64)> = Vec::new();
    let mut camera_az = Vec::new();
    let mut amps: Vec<f32> = Vec::new();
    let mut pacer = Pacer::start(!opts.fast, opts.stop.clone());
    let mut done = 0u64;
    let mut result: Result<(), SessionError> = Ok(());
    'run: while done < total_steps && !pacer.stopped() {
        let b0 = done;
        let n = batch.min(total_steps - done);
        // Camera frames due by the start of this batch (sim time); the latest one decides.
        // The stop flag is honoured per frame too: a batch may have many frames due.
        while !pacer.stopped() && next_frame as f64 * frame_period_s * 1000.0 <= b0 as f64 {
            let t_frame = next_frame as f64 * frame_period_s;
            next_frame += 1;
            let frame = match cam.capture(t_frame, &rig.chain.arm_state()) {
                Ok(f) => f,
                Err(e) => {
                    result = Err(e.into());
                    break 'run;
                }
            };
            let captured = pacer.clock_ms(t_frame * 1000.0);
            let p: Perceived = perception.perceive(&frame.image);
            frames += 1;
            frames_stim[0] += p.left as u64;
            frames_stim[1] += p.right as u64;
            if let Err(e) = rig.chain.outputs().frame(&frame, t_frame, &p) {
                result = Err(e);
                break 'run;
            }
            let want = [p.left, p.right];
            for s in 0..2 {
                if want[s] && !on[s] {
                    onset[s] = b0;
                }
            }
            if want != on {
                pending_change = Some(captured);
                stim_pads = stimulated_pads(want, &sides);
                close_interval(&mut intervals, &mut open_interval, b0, &sides);
                open_interval = Some((b0, want));
            }
            on = want;
        }
        // Real time: wait until this batch's last step has happened on the wall clock.
        pacer.wait_until_step(b0 + n);
        if let Some(captured) = pending_change.take() {
            frame_lat.add(pacer.clock_ms(b0 as f64) - captured, 1);
        }
        // This batch's stimulus per pad.
        amps.clear();
        amps.resize(n as usize * pads, 0.0);
        for s in 0..2 {
            if !on[s] {
                continue;
            }
            for k in 0..n {
                let a = waveform.at(b0 + k - onset[s]);
                if a != 0.0 {
                    for &p in &sides[s] {
                        amps[k as usize * pads + p] = a;
                    }
                }
            }
        }
        let pads_now = stim_pads.as_slice();
        let stepped = rig.advance(&amps, n as usize, &|_| pads_now, &mut |ev| {
            let n_sp = ev.detected.len() as u64;
            if n_sp > 0 {
                // The spike happened at the end of step t, on the loop's clock.
                spikes_since.push(((ev.t + 1) as f64, n_sp));
            }
            if let Some((d, arm)) = &ev.decision {
                camera_az.push((d.t_s, arm.camera_azimuth_deg()));
                if d.command.is_some() {
                    let sent = pacer.clock_ms((ev.t + 1) as f64);
                    for &(at, c) in &spikes_since {
                        // In real time a spike "happened" when its step was due on the wall
                        // clock: the loop's start plus its simulated time.
                        spike_lat.add(sent - at, c);
                    }
                }
                spikes_since.clear();
            }
        });
        if let Err(e) = stepped {
            result = Err(e);
            break;
        }
        done += n;
        pacer.batch_done(b0, n);
    }
    let wall = pacer.wall_seconds();
    // Whatever happened, the arm stops and the outputs are finished.
    let (end, finished) = rig.finish();
    result?;
    finished?;
    close_interval(&mut intervals, &mut open_interval, done, &sides);
    let interrupted = done < total_steps;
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
            &intervals,
            secs,
        )?;
        crate::io::plot::session::tracking(dir, &camera_az, target, secs, &intervals)?;
    }
    Ok(LoopSummary {
        engine: end.engine.kind().to_string(),
        adapter: end.engine.adapter(),
        arm: end.arm.name().to_string(),
        camera: cam.describe(),
        neurons: end.net.neurons(),
        synapses: end.net.synapses(),
        seed: end.net.seed,
        culture_seed: end.culture.seed,
        mode: if opts.fast { "fast" } else { "realtime" }.to_string(),
        stats,
        frames,
        stimulated_left_fraction: frames_stim[0] as f64 / frames.max(1) as f64,
        stimulated_right_fraction: frames_stim[1] as f64 / frames.max(1) as f64,
        realtime: pacer.report(done),
        latency_ms: Latencies {
            frame_to_stimulation: frame_lat.latency(),
            spike_to_command: spike_lat.latency(),
        },
        target_azimuth_deg: target,
        final_camera_azimuth_deg: final_az,
        tracking_error_deg: camera::wrap_deg(target - final_az),
        camera_azimuth_deg: camera_az,
        arm_fault: end.chain.arm_fault,
        interrupted,
        bursts: end.chain.analysis.summary(),
        evoked: end.chain.analysis.evoked(),
        backend: end.chain.summary,
        arm_record: end.chain.arm,
    })
}
