//! `culturesim loop --source lsl:NAME`: the closed loop on a real dish's live LSL stream, in
//! place of the simulated culture (the role of the paper's DAQ node, for today's rigs). The
//! camera, perception and stimulation decisions are the simulated loop's
//! ([`super::closed_loop`]); the engine is replaced by [`LiveSource`], and the decisions go out
//! as LSL markers for the rig's stimulator.

use serde::Serialize;

use super::closed_loop::{Frames, LoopOptions, Stimulation, Timing, take_frames, total_steps};
use crate::analysis::{BurstSummary, BurstTracker, TrackerSetup};
use crate::backend::{Backend, BackendSummary};
use crate::camera::{self, Perception};
use crate::io::lsl::local_clock;
use crate::io::lsl::publish::{LslSink, PublishOptions};
use crate::io::lsl::source::LiveSource;
use crate::io::lsl::stim::{LatencyLog, LatencyReport};
use crate::scene::{LoadedScene, PadSet};
use crate::session::{ArmRecord, Chain, Outputs, Pacer, PlotData, SessionError};
use crate::stimulus::Stimulus;

/// The summary JSON of `loop --source lsl:NAME` (a live dish: no culture, no engine).
#[derive(Debug, Clone, Serialize)]
pub struct LiveSummary {
    /// `lsl:NAME`.
    pub source: String,
    /// The stream's channels, rate, and the channels no electrode matched.
    pub stream_channels: usize,
    pub rate_hz: f64,
    pub ignored_channels: Vec<String>,
    pub arm: String,
    pub camera: String,
    /// Where the stimulation decisions went (`NAME-markers`) and the commands (`NAME-commands`).
    pub lsl: String,
    /// Steps (1 ms of the stream each) and samples taken.
    pub steps: u64,
    pub samples: u64,
    pub seconds: f64,
    pub wall_seconds: f64,
    pub frames: u64,
    pub stimulated_left_fraction: f64,
    pub stimulated_right_fraction: f64,
    /// Sample → arm command: from the LSL time of the last sample of a control period (on
    /// this machine's clock) to the command sent to the arm.
    pub sample_to_command_ms: LatencyReport,
    pub target_azimuth_deg: f64,
    pub final_camera_azimuth_deg: f64,
    pub tracking_error_deg: f64,
    pub camera_azimuth_deg: Vec<(f64, f64)>,
    pub arm_fault: Option<String>,
    pub interrupted: bool,
    #[serde(flatten)]
    pub backend: BackendSummary,
    #[serde(flatten)]
    pub arm_record: ArmRecord,
    pub bursts: BurstSummary,
}

/// The default name of a live loop's LSL output (its stimulation markers and commands).
pub const LIVE_LSL_NAME: &str = "culturesim-live";

/// Run the closed loop on a live LSL stream (`--source lsl:NAME`) in place of the simulator:
/// the backend and the arm on the stream's samples, one 1 ms step as soon as it has arrived;
/// perception's stimulation decisions go out as markers (`pulse`, `stimulation`) on
/// `--lsl`'s `NAME-markers` for the rig's stimulator, and are blanked in the backend as in the
/// simulated loop.
pub fn run_live(
    loaded: &LoadedScene,
    opts: LoopOptions,
    stream: &str,
    notice: &mut dyn FnMut(&str),
) -> Result<LiveSummary, SessionError> {
    let scene = &loaded.scene;
    let sim_only = [
        ("--culture", opts.culture.is_some()),
        ("--spikes", opts.spikes.is_some()),
        ("--openephys", opts.openephys.is_some()),
        ("--ground-truth", opts.ground_truth.is_some()),
        ("--lsl-stim", opts.lsl_stim.is_some()),
        ("--fast", opts.fast),
    ];
    if let Some((flag, _)) = sim_only.iter().find(|(_, on)| *on) {
        return Err(SessionError::Invalid(format!(
            "{flag} needs the simulated culture; a live source (--source lsl:{stream}) is paced \
             by its stream and has no neurons"
        )));
    }
    let duration_s = opts.duration_s.unwrap_or(scene.closed_loop.duration_s);
    let total = total_steps(duration_s)?;
    let camera = camera::open(&scene.camera, opts.camera.as_deref())?;
    let array = crate::culture::array_for(loaded)?;
    let mut arm_options = opts.arm_options.clone();
    arm_options.realtime = true;
    let arm_choice = opts.arm.unwrap_or(scene.arm.driver);
    let arm = crate::drivers::open_arm(arm_choice, scene, &arm_options)?;
    let backend = Backend::new(scene, &array)?;
    let mut outputs = Outputs::new(None, opts.sinks, array.electrodes.len())?;
    let out_name = opts
        .lsl
        .clone()
        .unwrap_or_else(|| LIVE_LSL_NAME.to_string());
    let mut publish = PublishOptions::from_scene(&out_name, scene, scene.run.seed);
    publish.signal = false;
    outputs.add_sink(Box::new(LslSink::open(&publish, &array)?));
    notice(&format!(
        "lsl: stimulation decisions on {out_name}-markers, commands on {out_name}-commands"
    ));
    let tracker = BurstTracker::new(TrackerSetup {
        array: &array,
        detect_from_step: scene.detector.window as u64,
        neurons: None,
        raster: false,
    });
    let mut chain = Chain::new(backend, arm, outputs, tracker);
    if opts.plots.is_some() {
        chain = chain.with_plots(PlotData::new(&array)?);
    }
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
    let waveform = Stimulus::from_scene(loaded, &array)?.waveform;
    let mut timing = Timing::default();
    // The loop's clock is the stream's: no pacing but the samples' arrival.
    let pacer = Pacer::start(false, opts.stop.clone());
    // The stream is connected last, once everything else is ready, so that its samples do not
    // pile up while the rest opens (they would reach the backend late); failing, the arm stops.
    let mut source =
        match LiveSource::open(stream, scene.lsl.timeout_s, &array, scene.readout.rate_hz()) {
            Ok(s) => s,
            Err(e) => {
                let _ = chain.finish();
                return Err(e.into());
            }
        };
    notice(&format!(
        "source: LSL stream {stream}, {} channels at {} Hz{}",
        source.channels(),
        source.rate_hz(),
        if source.ignored.is_empty() {
            String::new()
        } else {
            format!(
                " ({} channels match no electrode: {})",
                source.ignored.len(),
                source.ignored.join(", ")
            )
        }
    ));
    let started = std::time::Instant::now();
    let pads = array.electrodes.len();
    let mut rows = Vec::new();
    let mut amps = Vec::new();
    let mut latency = LatencyLog::default();
    let mut done = 0u64;
    let mut run = || -> Result<(), SessionError> {
        while done < total && !pacer.stopped() {
            let t = done;
            take_frames(&mut frames, t, &mut chain, &mut stim, &mut timing, &pacer)?;
            let Some(stamp) = source.next_step(&mut rows, &|| pacer.stopped())? else {
                break;
            };
            stim.fill(&waveform, t, 1, pads, &mut amps);
            let ev = chain.push(t, &rows, &amps, &stim.pads)?;
            if let Some((d, arm)) = &ev.decision {
                if d.command.is_some() {
                    latency.add((local_clock()? - stamp) * 1000.0);
                }
                timing.camera_az.push((d.t_s, arm.camera_azimuth_deg()));
            }
            done += 1;
        }
        Ok(())
    };
    let result = run();
    let wall = started.elapsed().as_secs_f64();
    // Whatever happened, the arm stops and the outputs are finished.
    let (end, finished) = chain.finish();
    result?;
    finished?;
    stim.close(done);
    let final_az = end.final_arm.camera_azimuth_deg();
    let target = scene.camera.target_azimuth_deg;
    if let (Some(dir), Some(data)) = (&opts.plots, &end.plot) {
        let secs = done as f64 / 1000.0;
        crate::io::plot::session::write_plots(
            dir,
            data,
            &end.summary,
            &end.analysis,
            &stim.intervals,
            secs,
        )?;
        crate::io::plot::session::tracking(dir, &timing.camera_az, target, secs, &stim.intervals)?;
    }
    Ok(LiveSummary {
        source: format!("lsl:{stream}"),
        stream_channels: source.channels(),
        rate_hz: source.rate_hz(),
        ignored_channels: source.ignored.clone(),
        arm: arm_choice.name().to_string(),
        camera: frames.camera.describe(),
        lsl: out_name,
        steps: done,
        samples: source.samples,
        seconds: done as f64 / 1000.0,
        wall_seconds: wall,
        frames: frames.taken,
        stimulated_left_fraction: frames.stimulating[0] as f64 / frames.taken.max(1) as f64,
        stimulated_right_fraction: frames.stimulating[1] as f64 / frames.taken.max(1) as f64,
        sample_to_command_ms: latency.report(),
        target_azimuth_deg: target,
        final_camera_azimuth_deg: final_az,
        tracking_error_deg: camera::wrap_deg(target - final_az),
        camera_azimuth_deg: timing.camera_az,
        arm_fault: end.arm_fault,
        interrupted: done < total,
        bursts: end.analysis.summary(),
        backend: end.summary,
        arm_record: end.arm,
    })
}
