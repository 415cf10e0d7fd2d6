//! `run`, `replay` and `loop`: the commands that step a session, with their one-line reports
//! and exit codes (1 when a run was interrupted, had neuron faults, or the arm faulted).

use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::ValueEnum;

use super::args::{LoopArgs, ReplayArgs, RunArgs, SceneArgs};
use super::{load, note, stop_on_signal, write_summary};
use crate::commands::closed_loop::{LoopOptions, run_loop};
use crate::commands::live_source::run_live;
use crate::commands::replay::{ReplayOptions, replay as replay_lvm};
use crate::commands::run::{RunOptions, run as run_scene};
use crate::files::claim::Claims;
use crate::io::record::{Recorder, Sink};
use crate::scene::EngineChoice;
use crate::session::Stats;

/// The scene overrides of `run`/`loop` with `--engine` as `run.engine`, after checking
/// `--duration`.
fn with_engine(
    args: &SceneArgs,
    engine: Option<EngineChoice>,
    duration: Option<f64>,
) -> Result<SceneArgs> {
    let mut args = args.clone();
    if let Some(e) = engine.and_then(|e| e.to_possible_value()) {
        args.set.push(format!("run.engine={}", e.get_name()));
    }
    if let Some(d) = duration
        && !(d > 0.0 && d.is_finite() && d <= 1e7)
    {
        bail!("--duration {d}: must be a positive number of seconds, at most 1e7 (115 days)");
    }
    Ok(args)
}

/// `flag` needs liblsl: an error naming it and where it was looked for, before any work.
fn need_liblsl(flag: &str) -> Result<()> {
    match crate::io::lsl::available() {
        Ok(_) => Ok(()),
        Err(e) => bail!("{flag} needs liblsl: {e}"),
    }
}

/// Exit code 1 (with a line saying why) for neuron faults.
fn faults_code(stats: &Stats) -> ExitCode {
    if stats.faults > 0 {
        note(&format!(
            "{} neuron faults (state left the finite range and was reset)",
            stats.faults
        ));
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// `culturesim run`.
pub fn run(a: RunArgs) -> Result<ExitCode> {
    let args = with_engine(&a.scene_args, a.engine, a.duration)?;
    // Every output checked, distinct and this process's own before any work (held to the end).
    let stim_record = a.lvm.as_deref().map(crate::session::stimrecord::path_for);
    let _outputs = Claims::new()
        .file("--lvm", a.lvm.as_deref())
        .file("the stimulation record of --lvm", stim_record.as_deref())
        .file("--summary", a.outputs.summary.as_deref())
        .file("--spikes", a.spikes.as_deref())
        .file("--nwb", a.nwb.as_deref())
        .file("--ground-truth", a.ground_truth.as_deref())
        .folder("--openephys", a.openephys.as_deref())
        .file("--record", a.outputs.record.as_deref())
        .folder("--plots", a.outputs.plots.as_deref())
        .input("the scene", Some(&a.scene))
        .input("the culture file (--culture)", a.culture.as_deref())
        .acquire()?;
    if a.lsl.is_some() {
        need_liblsl("--lsl")?;
    }
    let loaded = load(Some(&a.scene), &args)?;
    // The NWB writer is Python's: missing, it is named before any work (exit 2).
    if a.nwb.is_some() {
        crate::io::nwb::check_python()?;
    }
    let opts = RunOptions {
        nwb: a.nwb,
        openephys: a.openephys,
        ground_truth: a.ground_truth,
        culture: a.culture,
        duration_s: a.duration,
        lvm: a.lvm,
        spikes: a.spikes,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        stop: Some(stop_on_signal()),
        plots: a.outputs.plots.clone(),
        record: a.outputs.record.clone(),
        gpu_batch: None,
        lsl: a.lsl,
        save_culture: a.save_culture,
    };
    let s = run_scene(&loaded, &opts, &mut |line| note(line))?;
    let st = &s.stats;
    note(&format!(
        "ran {:.1} s of culture ({} neurons, {} synapses) in {:.2} s: {:.1}x real time, \
         {} spikes, {:.2} Hz mean",
        st.bio_seconds,
        s.neurons,
        s.synapses,
        st.wall_seconds,
        st.realtime_factor,
        st.spikes_total,
        st.mean_rate_hz
    ));
    write_summary(&s, a.outputs.summary.as_deref())?;
    if s.interrupted {
        note(&format!(
            "interrupted after {:.3} s of culture; files are complete up to there",
            st.bio_seconds
        ));
        return Ok(ExitCode::from(1));
    }
    Ok(faults_code(st))
}

/// `culturesim replay`.
pub fn replay(a: ReplayArgs) -> Result<ExitCode> {
    let stim_record = crate::session::stimrecord::path_for(&a.lvm);
    let _outputs = Claims::new()
        .file("--summary", a.outputs.summary.as_deref())
        .file("--record", a.outputs.record.as_deref())
        .folder("--plots", a.outputs.plots.as_deref())
        .input("the recording", Some(&a.lvm))
        .input("the recording's stimulation record", Some(&stim_record))
        .input("the scene (--scene)", a.scene.as_deref())
        .acquire()?;
    let loaded = load(a.scene.as_deref(), &a.scene_args)?;
    let opts = ReplayOptions {
        realtime: a.realtime,
        stop: Some(stop_on_signal()),
        plots: a.outputs.plots.clone(),
        record: a.outputs.record.clone(),
        scene_given: a.scene.is_some(),
    };
    let s = replay_lvm(&loaded, &a.lvm, &opts, &mut |line| note(line))?;
    note(&format!(
        "replayed {} dish states ({:.1} s) in {:.2} s: {} commands, total motion {}",
        s.dish_states,
        s.seconds,
        s.wall_seconds,
        s.backend.commands.len(),
        s.backend.final_total_motion
    ));
    write_summary(&s, a.outputs.summary.as_deref())?;
    Ok(if s.interrupted {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// `culturesim loop`.
pub fn closed_loop(a: LoopArgs) -> Result<ExitCode> {
    let args = with_engine(&a.scene_args, a.engine, a.duration)?;
    let _outputs = Claims::new()
        .file("--summary", a.summary.as_deref())
        .file("--spikes", a.spikes.as_deref())
        .file("--ground-truth", a.ground_truth.as_deref())
        .folder("--openephys", a.openephys.as_deref())
        .file("--record", a.record.as_deref())
        .file("--can-log", a.can_log.as_deref())
        .folder("--plots", a.plots.as_deref())
        .input("the scene", Some(&a.scene))
        .input("the culture file (--culture)", a.culture.as_deref())
        .acquire()?;
    // liblsl is named before any work, as a missing Python is for --nwb.
    for (flag, on) in [
        ("--lsl", a.lsl.is_some()),
        ("--lsl-stim", a.lsl_stim.is_some()),
        ("--source lsl:", a.source.starts_with("lsl:")),
    ] {
        if on {
            need_liblsl(flag)?;
        }
    }
    let loaded = load(Some(&a.scene), &args)?;
    let names = crate::session::channel_names(&loaded)?;
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if let Some(p) = &a.record {
        sinks.push(Box::new(Recorder::create(p, &names)?));
    }
    if let Some(addr) = &a.live {
        let server = crate::io::live::LiveServer::start(addr, &names)?;
        note(&format!(
            "live: Foxglove WebSocket server on ws://{}",
            server.local_addr()
        ));
        sinks.push(Box::new(server));
    }
    let opts = LoopOptions {
        culture: a.culture,
        duration_s: a.duration,
        fast: a.fast,
        arm: a.arm,
        arm_options: crate::drivers::ArmOptions {
            can: a.can,
            can_log: a.can_log,
            realtime: !a.fast,
        },
        camera: a.camera,
        sinks,
        stop: Some(stop_on_signal()),
        plots: a.plots,
        spikes: a.spikes,
        openephys: a.openephys,
        ground_truth: a.ground_truth,
        gpu_batch: None,
        lsl: a.lsl,
        lsl_stim: a.lsl_stim,
        save_culture: a.save_culture,
    };
    let source = match a.source.as_str() {
        "sim" => None,
        spec => match spec.strip_prefix("lsl:") {
            Some(name) if !name.is_empty() => Some(name.to_string()),
            _ => bail!("--source {spec}: give `sim` or `lsl:NAME` (a live LSL stream's name)"),
        },
    };
    if let Some(name) = source {
        let s = run_live(&loaded, opts, &name, &mut |line| note(line))?;
        let l = &s.sample_to_command_ms;
        note(&format!(
            "live loop ran {:.1} s of {} in {:.2} s: {} samples, {} frames, {} commands, \
             sample → command p99 {} ms, camera at {:.1}° (error {:.1}°)",
            s.seconds,
            s.source,
            s.wall_seconds,
            s.samples,
            s.frames,
            s.backend.commands.len(),
            l.p99.map_or("–".to_string(), |v| format!("{v:.2}")),
            s.final_camera_azimuth_deg,
            s.tracking_error_deg
        ));
        write_summary(&s, a.summary.as_deref())?;
        if let Some(f) = &s.arm_fault {
            note(&format!("the arm faulted and stopped moving: {f}"));
            return Ok(ExitCode::from(1));
        }
        return Ok(if s.interrupted {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        });
    }
    let s = run_loop(&loaded, opts, &mut |line| note(line))?;
    if let Some(l) = &s.lsl_stimulation {
        note(&format!(
            "lsl-stim {}: {} commands accepted, {} refused; command → pulse p99 {} ms",
            l.stream,
            l.accepted,
            l.refused,
            l.latency_ms
                .p99
                .map_or("–".to_string(), |v| format!("{v:.2}"))
        ));
    }
    note(&format!(
        "loop ran {:.1} s ({}) in {:.2} s: {} frames, {} commands, camera at {:.1}°, \
         target at {:.1}° (error {:.1}°), {} deadline misses",
        s.stats.bio_seconds,
        s.mode,
        s.stats.wall_seconds,
        s.frames,
        s.backend.commands.len(),
        s.final_camera_azimuth_deg,
        s.target_azimuth_deg,
        s.tracking_error_deg,
        s.realtime.deadline_misses
    ));
    write_summary(&s, a.summary.as_deref())?;
    if let Some(f) = &s.arm_fault {
        note(&format!("the arm faulted and stopped moving: {f}"));
    }
    if s.interrupted {
        note(&format!(
            "interrupted after {:.3} s; the arm was stopped and the files are complete",
            s.stats.bio_seconds
        ));
        return Ok(ExitCode::from(1));
    }
    if s.arm_fault.is_some() {
        return Ok(ExitCode::from(1));
    }
    Ok(faults_code(&s.stats))
}
