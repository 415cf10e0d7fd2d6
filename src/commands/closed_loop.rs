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
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::backend::{Backend, BackendSummary};
use crate::camera::{self, Perceived, Perception};
use crate::commands::run::{DishStates, RunOptions, culture_for};
use crate::drivers::{self, ArmOptions};
use crate::engine::{self, BatchOutput, EngineOptions, Network};
use crate::io::record::Sink;
use crate::scene::{ArmDriver, LoadedScene, StimTarget};
use crate::stimulus::{ScheduledEpoch, Stimulus};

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
    /// Write the plots (the backend's four, and `tracking.png`) into this folder.
    pub plots: Option<PathBuf>,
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

/// Wall-clock pacing of a real-time loop.
#[derive(Debug, Clone, Serialize)]
pub struct Realtime {
    /// Steps of batches that finished after the next batch was due.
    pub deadline_misses: u64,
    pub max_lag_ms: f64,
    pub mean_lag_ms: f64,
    /// Steps run.
    pub steps: u64,
}

/// Median and maximum of a latency, ms (`null` when nothing was measured).
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub median: Option<f64>,
    pub max: Option<f64>,
    pub count: u64,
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
    pub seed: u64,
    /// `"realtime"` or `"fast"`.
    pub mode: String,
    pub bio_seconds: f64,
    pub wall_seconds: f64,
    pub realtime_factor: f64,
    pub spikes_total: u64,
    pub mean_rate_hz: f64,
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
}

/// A latency histogram in 0.1 ms bins up to 100 s (bounded memory however long the run).
struct Histogram {
    bins: Vec<u64>,
    count: u64,
    max: f64,
}

impl Histogram {
    const BIN_MS: f64 = 0.1;
    const BINS: usize = 1_000_000;

    fn new() -> Self {
        Self {
            bins: Vec::new(),
            count: 0,
            max: f64::NEG_INFINITY,
        }
    }

    fn add(&mut self, ms: f64, n: u64) {
        if n == 0 || !ms.is_finite() {
            return;
        }
        let ms = ms.max(0.0);
        let b = ((ms / Self::BIN_MS) as usize).min(Self::BINS - 1);
        if self.bins.len() <= b {
            self.bins.resize(b + 1, 0);
        }
        self.bins[b] += n;
        self.count += n;
        self.max = self.max.max(ms);
    }

    fn latency(&self) -> Latency {
        if self.count == 0 {
            return Latency {
                median: None,
                max: None,
                count: 0,
            };
        }
        let half = self.count.div_ceil(2);
        let mut seen = 0;
        let mut median = 0.0;
        for (b, &n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= half {
                median = (b as f64 + 0.5) * Self::BIN_MS;
                break;
            }
        }
        Latency {
            median: Some(median.min(self.max)),
            max: Some(self.max),
            count: self.count,
        }
    }
}

/// Run the closed loop.
pub fn run_loop(
    loaded: &LoadedScene,
    mut opts: LoopOptions,
    notice: &mut dyn FnMut(&str),
) -> anyhow::Result<LoopSummary> {
    let scene = &loaded.scene;
    let duration_s = opts.duration_s.unwrap_or(scene.closed_loop.duration_s);
    if !(duration_s > 0.0 && duration_s.is_finite()) {
        anyhow::bail!("--duration {duration_s}: must be a positive number of seconds");
    }
    let total_steps = (duration_s * 1000.0).round() as u64;
    let (culture, _) = culture_for(
        loaded,
        &RunOptions {
            culture: opts.culture.clone(),
            ..Default::default()
        },
    )?;
    // The waveform only: perception decides where and when.
    let stimulus = Stimulus::from_scene(loaded, &culture.layout)?;
    let waveform = stimulus.waveform.clone();
    let layout = &culture.layout;
    let sides = [
        layout.pads(&crate::scene::PadSet::Named("left".into()), "left")?,
        layout.pads(&crate::scene::PadSet::Named("right".into()), "right")?,
    ];
    let mut cam = camera::open(&scene.camera, opts.camera.as_deref())?;
    let perception = Perception::new(&scene.perception);
    let choice = opts.arm.unwrap_or(scene.arm.driver);
    let mut arm_opts = opts.arm_options.clone();
    arm_opts.realtime = !opts.fast;
    let arm = drivers::open_arm(choice, scene, &arm_opts)?;

    let net = Network::from_culture(&culture, scene)?;
    let (mut engine, line) = engine::open(net, &EngineOptions::from_scene(scene))?;
    notice(&line);
    notice(&format!(
        "loop: {}, {} arm, {}",
        cam.describe(),
        choice.name(),
        if opts.fast {
            "as fast as possible"
        } else {
            "paced by the wall clock"
        }
    ));
    let net = engine.network().clone();
    let pads = net.pads();
    let dish = DishStates::new(loaded, &culture);
    let to_readout_only = scene.stimulus.target == StimTarget::Readout;
    let mut backend = Backend::new(scene, layout)?.with_arm(arm);
    if opts.plots.is_some() {
        backend.collect_plot_data(layout)?;
    }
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
    let mut zero: Vec<f32> = Vec::new();
    let mut out = BatchOutput::default();
    let mut row = vec![0f64; pads];
    let (mut spikes, mut done) = (0u64, 0u64);
    let (mut lag_sum, mut lag_max, mut lag_n, mut missed) = (0.0f64, 0.0f64, 0u64, 0u64);
    let stopped = || {
        opts.stop
            .as_ref()
            .is_some_and(|f| f.load(Ordering::Relaxed))
    };
    let t0 = Instant::now();
    let wall_ms = |t0: Instant| t0.elapsed().as_secs_f64() * 1000.0;
    let fast = opts.fast;
    let mut result: anyhow::Result<()> = Ok(());
    while done < total_steps && !stopped() {
        let b0 = done;
        let n = batch.min(total_steps - done);
        // Camera frames due by the start of this batch (sim time); the latest one decides.
        while next_frame as f64 * frame_period_s * 1000.0 <= b0 as f64 {
            let t_frame = next_frame as f64 * frame_period_s;
            next_frame += 1;
            let frame = match cam.capture(t_frame, &backend.arm_state()) {
                Ok(f) => f,
                Err(e) => {
                    result = Err(e.into());
                    break;
                }
            };
            let captured = if fast { t_frame * 1000.0 } else { wall_ms(t0) };
            let p: Perceived = perception.perceive(&frame.image);
            frames += 1;
            frames_stim[0] += p.left as u64;
            frames_stim[1] += p.right as u64;
            for sink in opts.sinks.iter_mut() {
                if let Err(e) = sink
                    .camera_frame(&frame)
                    .and_then(|_| sink.perception(t_frame, &p))
                {
                    result = Err(e.into());
                }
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
        if result.is_err() {
            break;
        }
        // Real time: wait until this batch's last step has happened on the wall clock.
        if !fast {
            let due = Duration::from_millis(b0 + n);
            let el = t0.elapsed();
            if el < due {
                std::thread::sleep(due - el);
            }
        }
        if let Some(captured) = pending_change.take() {
            let start = if fast { b0 as f64 } else { wall_ms(t0) };
            frame_lat.add(start - captured, 1);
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
        let stepped = if to_readout_only {
            zero.clear();
            zero.resize(amps.len(), 0.0);
            engine.step_batch(&zero, n as usize, &mut out)
        } else {
            engine.step_batch(&amps, n as usize, &mut out)
        };
        if let Err(e) = stepped {
            result = Err(e.into());
            break;
        }
        spikes += out.spikes_total();
        for k in 0..n as usize {
            let t = out.first_step + k as u64;
            dish.fill(&out, k, &amps[k * pads..(k + 1) * pads], &mut row);
            backend.push_stimulated(&row, &amps[k * pads..(k + 1) * pads]);
            let n_sp = backend.last_spikes().len() as u64;
            if n_sp > 0 {
                // The spike happened at the end of step t, on the loop's clock.
                spikes_since.push(((t + 1) as f64, n_sp));
            }
            let sent_at = |t0: Instant| if fast { (t + 1) as f64 } else { wall_ms(t0) };
            if let Some(d) = backend.last_decision() {
                camera_az.push((d.t_s, d.arm.camera_azimuth_deg()));
                if d.command.is_some() {
                    let sent = sent_at(t0);
                    for &(at, c) in &spikes_since {
                        // In real time a spike "happened" when its step was due on the wall
                        // clock: the loop's start plus its simulated time.
                        spike_lat.add(sent - at, c);
                    }
                }
                spikes_since.clear();
            }
            for sink in opts.sinks.iter_mut() {
                let t_s = backend.time_s();
                let mut r = sink.dish_state(t_s, &row);
                for &c in backend.last_spikes() {
                    r = r.and_then(|_| sink.spike(t_s, c));
                }
                if let Some(d) = backend.last_decision() {
                    r = r.and_then(|_| sink.decision(d.t_s, &d.v, d.command.as_deref(), &d.arm));
                }
                r = r.and_then(|_| sink.stimulation(t_s, &stim_pads));
                if let Err(e) = r {
                    result = Err(e.into());
                }
            }
        }
        done += n;
        if !fast {
            let lag = wall_ms(t0) - (b0 + n) as f64;
            lag_sum += lag;
            lag_n += 1;
            lag_max = lag_max.max(lag);
            if lag > n as f64 {
                missed += n;
            }
        }
        if result.is_err() {
            break;
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let arm_fault = backend.arm_fault();
    // Whatever happened, the arm stops and the outputs are finished.
    backend.stop_arm();
    for sink in opts.sinks.drain(..) {
        if let Err(e) = sink.finish() {
            result = result.and(Err(e.into()));
        }
    }
    result?;
    close_interval(&mut intervals, &mut open_interval, done, &sides);
    let interrupted = done < total_steps;
    let bio = (done as f64 / 1000.0).max(1e-3);
    let final_az = backend.arm_state().camera_azimuth_deg();
    let target = scene.camera.target_azimuth_deg;
    let backend_summary = backend.summary();
    if let (Some(dir), Some(data)) = (&opts.plots, backend.plot_data()) {
        let secs = done as f64 / 1000.0;
        crate::backend::plots::write_plots(dir, data, &backend_summary, &intervals, secs)
            .map_err(anyhow::Error::msg)?;
        let mut p = crate::io::plot::LinePlot::new(
            "Closed-loop tracking: where the gripper camera looks, and the target",
            "time (s)",
            "azimuth (deg)",
        );
        let mut az = vec![(0.0, camera_az.first().map_or(0.0, |&(_, a)| a))];
        az.extend(camera_az.iter().copied());
        p.add("camera", az);
        p.add("target", vec![(0.0, target), (secs, target)]);
        p.bands = crate::backend::plots::bands(&intervals);
        p.save(&dir.join("tracking.png"))
            .map_err(anyhow::Error::msg)?;
    }
    Ok(LoopSummary {
        engine: engine.kind().to_string(),
        adapter: engine.adapter(),
        arm: choice.name().to_string(),
        camera: cam.describe(),
        neurons: net.neurons(),
        synapses: net.synapses(),
        seed: culture.seed,
        mode: if fast { "fast" } else { "realtime" }.to_string(),
        bio_seconds: bio,
        wall_seconds: wall,
        realtime_factor: if wall > 0.0 {
            bio / wall
        } else {
            f64::INFINITY
        },
        spikes_total: spikes,
        mean_rate_hz: spikes as f64 / (net.neurons().max(1) as f64 * bio),
        frames,
        stimulated_left_fraction: frames_stim[0] as f64 / frames.max(1) as f64,
        stimulated_right_fraction: frames_stim[1] as f64 / frames.max(1) as f64,
        realtime: Realtime {
            deadline_misses: missed,
            max_lag_ms: if lag_n > 0 { lag_max } else { 0.0 },
            mean_lag_ms: if lag_n > 0 {
                lag_sum / lag_n as f64
            } else {
                0.0
            },
            steps: done,
        },
        latency_ms: Latencies {
            frame_to_stimulation: frame_lat.latency(),
            spike_to_command: spike_lat.latency(),
        },
        target_azimuth_deg: target,
        final_camera_azimuth_deg: final_az,
        tracking_error_deg: camera::wrap_deg(target - final_az),
        camera_azimuth_deg: camera_az,
        arm_fault,
        interrupted,
        backend: backend_summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_median_and_max() {
        let mut h = Histogram::new();
        assert!(h.latency().median.is_none());
        for ms in [1.0, 2.0, 3.0, 100.0] {
            h.add(ms, 1);
        }
        h.add(2.0, 3);
        let l = h.latency();
        assert_eq!(l.count, 7);
        assert!((l.median.unwrap() - 2.05).abs() < 1e-9, "{l:?}");
        assert_eq!(l.max, Some(100.0));
    }
}
