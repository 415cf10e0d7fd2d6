//! The command line: raw flags (clap) → a validated scene → the library. `main` is a thin shell
//! around [`main`] here.
//!
//! Exit codes: 0 success · 1 the run completed but something it reports went wrong · 2 bad input
//! or failure to start (clap's usage errors are 2 as well).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};

pub mod arm;

use crate::culture::{self, file, map, stats};
use crate::engine::single;
use crate::scene::{self, LoadedScene};

/// culturesim: cultured neuronal networks on multi-electrode arrays, simulated for closed-loop
/// experiments.
#[derive(Debug, Parser)]
#[command(name = "culturesim", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Scene overrides every command takes, applied after the scene file.
#[derive(Debug, Args, Clone, Default)]
pub struct SceneArgs {
    /// Override a scene key, e.g. --set plating.density_per_mm2=800 (repeatable, in order).
    #[arg(long = "set", value_name = "KEY=VALUE", global = true)]
    pub set: Vec<String>,
    /// Seed of every random draw (same as --set run.seed=N, applied last).
    #[arg(long, value_name = "N", global = true)]
    pub seed: Option<u64>,
}

/// What `run` and `replay` write besides their pad voltages.
#[derive(Debug, Args, Clone, Default)]
pub struct OutputArgs {
    /// Write the summary JSON to this file (default: stdout).
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// Write plots (total motion as in Figure 3, raster, pad traces, activation) here.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Record every message (dish states, spikes, activation, commands, arm, stimulation) to
    /// an MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Plate and grow the culture a scene describes and write it to a culture file.
    Build {
        /// Scene file (TOML), e.g. scenes/paper_left_right.toml.
        scene: PathBuf,
        /// Culture file to write.
        #[arg(short, long, value_name = "FILE")]
        output: PathBuf,
        /// Also draw the culture (adhesion map, cells, connections, electrodes) to a PNG.
        #[arg(long, value_name = "FILE.png")]
        map: Option<PathBuf>,
        /// Print the culture's statistics as JSON on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Print the statistics of a culture file, or of the culture a scene file would build.
    Info {
        /// Culture file (from `build`) or scene file (TOML; built in memory, --set/--seed apply).
        file: PathBuf,
        /// JSON on stdout instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Run a scene headless, as fast as possible: pad voltages to an LVM file, a summary.
    Run {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Use this culture file instead of building the scene's culture.
        #[arg(long, value_name = "FILE")]
        culture: Option<PathBuf>,
        /// Biological time to simulate, s (default: the scene's schedule).
        #[arg(long, value_name = "SECONDS")]
        duration: Option<f64>,
        /// Engine: auto, gpu or cpu (same as --set run.engine=...).
        #[arg(long)]
        engine: Option<String>,
        /// Write the 60 pad voltages to this LVM file (1 ms per row, volts).
        #[arg(long, value_name = "FILE.lvm")]
        lvm: Option<PathBuf>,
        #[command(flatten)]
        outputs: OutputArgs,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Play an LVM recording through the backend as if it came from a culture.
    Replay {
        /// The recording (channels named by electrode).
        lvm: PathBuf,
        /// Scene for the backend and the electrode layout (default: the built-in defaults, the
        /// paper's settings).
        #[arg(long, value_name = "SCENE")]
        scene: Option<PathBuf>,
        /// Pace the dish states to the wall clock (1 ms each) instead of as fast as possible.
        #[arg(long)]
        realtime: bool,
        #[command(flatten)]
        outputs: OutputArgs,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Run one isolated, noise-free neuron under constant current and print its spike times.
    Neuron {
        /// Neuron type: rs, fs, ib, ch, lts, tc, rz (Izhikevich) or lif.
        #[arg(long = "type", value_name = "TYPE")]
        neuron_type: String,
        /// Constant input current (model units; Izhikevich's I).
        #[arg(long, allow_negative_numbers = true)]
        current: f32,
        /// Duration, ms (= steps).
        #[arg(long = "duration-ms", value_name = "T")]
        duration_ms: u64,
        /// Engine: cpu or gpu.
        #[arg(long, default_value = "cpu")]
        engine: String,
        /// {"spike_times_ms": [...]} on stdout.
        #[arg(long)]
        json: bool,
        /// Plot the membrane voltage to a PNG.
        #[arg(long, value_name = "FILE.png")]
        plot: Option<PathBuf>,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Benchmark the engines over culture sizes (same density, larger dish).
    Bench {
        /// Scene whose culture is scaled (default: the paper scene).
        #[arg(long, value_name = "SCENE")]
        scene: Option<PathBuf>,
        /// Neuron counts, comma-separated.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "1000,10000,100000,1000000"
        )]
        neurons: Vec<usize>,
        /// Engines, comma-separated: cpu, gpu (default: cpu, and gpu where a hardware adapter
        /// exists).
        #[arg(long, value_delimiter = ',')]
        engine: Vec<String>,
        /// Biological seconds simulated per measurement.
        #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
        duration: f64,
        /// JSON list on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// List the GPU adapters wgpu sees.
    Devices {
        /// JSON on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Run the closed loop: camera → stimulation → culture → backend → decoder → arm → camera,
    /// paced by the wall clock (or as fast as possible with --fast).
    Loop {
        /// Scene file (TOML), e.g. scenes/closed_loop_tracking.toml.
        scene: PathBuf,
        /// Use this culture file instead of building the scene's culture.
        #[arg(long, value_name = "FILE")]
        culture: Option<PathBuf>,
        /// Engine: auto, gpu or cpu (default: the scene's run.engine).
        #[arg(long)]
        engine: Option<String>,
        /// Arm: sim (simulated), manus-sim (the Manus driver against its emulator) or manus
        /// (a real arm on --can IFACE); default: the scene's arm.driver.
        #[arg(long, value_name = "ARM")]
        arm: Option<String>,
        /// SocketCAN interface of a real Manus ARM, e.g. can0.
        #[arg(long, value_name = "IFACE")]
        can: Option<String>,
        /// Log every CAN frame in candump's log format.
        #[arg(long, value_name = "FILE")]
        can_log: Option<PathBuf>,
        /// Camera: sim, dir:PATH (a folder of images) or v4l:DEVICE (needs the v4l feature);
        /// default: the scene's camera.source.
        #[arg(long, value_name = "SPEC")]
        camera: Option<String>,
        /// Length, s (default: the scene's loop.duration_s).
        #[arg(long, value_name = "SECONDS")]
        duration: Option<f64>,
        /// As fast as possible, with the same logic and results as real time.
        #[arg(long)]
        fast: bool,
        /// Record every message (dish states, spikes, activation, commands, arm, stimulation,
        /// camera frames, perception) to an MCAP file.
        #[arg(long, value_name = "FILE.mcap")]
        record: Option<PathBuf>,
        /// Write plots (total motion, raster, pad traces, activation, tracking) here.
        #[arg(long, value_name = "DIR")]
        plots: Option<PathBuf>,
        /// Serve the running loop over the Foxglove WebSocket protocol.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<String>,
        /// Write the summary JSON to this file (default: stdout).
        #[arg(long, value_name = "FILE")]
        summary: Option<PathBuf>,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
    /// Bring-up commands for a Manus ARM on a CAN bus: status, fold-out, fold-in, jog.
    Arm(arm::ArmArgs),
    /// Print a scene with every key and default written out, after --set and --seed.
    Scene {
        /// Scene file (TOML); the built-in defaults when absent.
        scene: Option<PathBuf>,
        #[command(flatten)]
        scene_args: SceneArgs,
    },
}

/// Parse the process arguments and run; the exit code per the module doc.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            note(&format!("error: {e:#}"));
            ExitCode::from(2)
        }
    }
}

/// Run one parsed command line.
pub fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Build {
            scene,
            output,
            map: map_png,
            json,
            scene_args,
        } => {
            let loaded = load(Some(&scene), &scene_args)?;
            let built = culture::build(&loaded)?;
            file::save(&built.culture, &output)?;
            if let Some(png) = &map_png {
                map::save_png(&built.culture, &built.map, png).map_err(anyhow::Error::msg)?;
            }
            let st = stats::stats(&built.culture);
            note(&format!(
                "built {}: {} cells alive of {} plated, {} synapses (mean out-degree {:.2}); \
                 plating {:.2} s, growth {:.2} s",
                output.display(),
                st.cells_alive,
                st.cells_plated,
                st.synapses,
                st.mean_out_degree,
                built.plating_seconds,
                built.growth_seconds
            ));
            if json {
                stdout(&format!("{}\n", serde_json::to_string_pretty(&st)?))?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Info {
            file: path,
            json,
            scene_args,
        } => {
            let culture = if file::looks_like_culture(&path) {
                if !scene_args.set.is_empty() || scene_args.seed.is_some() {
                    bail!(
                        "{} is a culture file, already built: --set and --seed apply to scene \
                         files (rebuild it with `culturesim build SCENE --set ...`)",
                        path.display()
                    );
                }
                file::load(&path)?
            } else {
                // Not a culture file: read it as a scene and build it in memory.
                let loaded = load(Some(&path), &scene_args)?;
                culture::build(&loaded)?.culture
            };
            let st = stats::stats(&culture);
            if json {
                stdout(&format!("{}\n", serde_json::to_string_pretty(&st)?))?;
            } else {
                stdout(&st.to_text())?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Run {
            scene,
            culture,
            duration,
            engine,
            lvm,
            outputs,
            scene_args,
        } => {
            let args = with_engine(&scene_args, engine.as_deref(), duration)?;
            let loaded = load(Some(&scene), &args)?;
            let opts = crate::commands::run::RunOptions {
                culture,
                duration_s: duration,
                lvm,
                progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
                stop: Some(stop_on_signal()),
                plots: outputs.plots.clone(),
                record: outputs.record.clone(),
            };
            let s = crate::commands::run::run(&loaded, &opts, &mut |line| note(line))?;
            note(&format!(
                "ran {:.1} s of culture ({} neurons, {} synapses) in {:.2} s: {:.1}x real time, \
                 {} spikes, {:.2} Hz mean",
                s.bio_seconds,
                s.neurons,
                s.synapses,
                s.wall_seconds,
                s.realtime_factor,
                s.spikes_total,
                s.mean_rate_hz
            ));
            write_summary(&s, outputs.summary.as_deref())?;
            if s.interrupted {
                note(&format!(
                    "interrupted after {:.3} s of culture; files are complete up to there",
                    s.bio_seconds
                ));
            }
            Ok(if s.interrupted {
                ExitCode::from(1)
            } else if s.faults > 0 {
                note(&format!(
                    "{} neuron faults (state left the finite range and was reset)",
                    s.faults
                ));
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Replay {
            lvm,
            scene,
            realtime,
            outputs,
            scene_args,
        } => {
            let loaded = load(scene.as_deref(), &scene_args)?;
            let s = crate::commands::run::replay(
                &loaded,
                &lvm,
                realtime,
                Some(stop_on_signal()),
                outputs.plots.as_deref(),
                outputs.record.as_deref(),
            )?;
            note(&format!(
                "replayed {} dish states ({:.1} s) in {:.2} s: {} commands, total motion {}",
                s.dish_states,
                s.seconds,
                s.wall_seconds,
                s.backend.commands.len(),
                s.backend.final_total_motion
            ));
            write_summary(&s, outputs.summary.as_deref())?;
            Ok(if s.interrupted {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Neuron {
            neuron_type,
            current,
            duration_ms,
            engine,
            json,
            plot,
            scene_args,
        } => {
            no_scene_args("neuron", &scene_args)?;
            let t: single::SingleType = neuron_type.parse().map_err(anyhow::Error::msg)?;
            let engine = parse_engine(&engine)?;
            if !current.is_finite() {
                bail!("--current must be a finite number");
            }
            if duration_ms == 0 || duration_ms > 100_000_000 {
                bail!("--duration-ms must be within [1, 100000000]");
            }
            let r = single::run_single(t, current, duration_ms, engine)?;
            if json {
                let v = serde_json::json!({ "spike_times_ms": r.spike_times_ms });
                stdout(&format!("{v}\n"))?;
            } else {
                let times: Vec<String> = r.spike_times_ms.iter().map(|t| t.to_string()).collect();
                stdout(&format!(
                    "{} spikes in {duration_ms} ms ({}): {}\n",
                    r.spike_times_ms.len(),
                    r.adapter,
                    times.join(" ")
                ))?;
            }
            if let Some(png) = plot {
                let mut p = crate::io::plot::LinePlot::new(
                    &format!("{neuron_type} neuron, I = {current}"),
                    "time (ms)",
                    "v (mV)",
                );
                p.add(
                    "v",
                    r.trace_mv
                        .iter()
                        .enumerate()
                        .map(|(k, &v)| ((k + 1) as f64, v))
                        .collect(),
                );
                p.marks = r.spike_times_ms.iter().map(|&t| t as f64).collect();
                p.save(&png).map_err(anyhow::Error::msg)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench {
            scene,
            neurons,
            engine,
            duration,
            json,
            scene_args,
        } => {
            if !(duration > 0.0 && duration <= 1e5) {
                bail!("--duration {duration}: must be within (0, 100000] seconds");
            }
            if neurons.is_empty()
                || neurons
                    .iter()
                    .any(|&n| n == 0 || n > crate::engine::MAX_NEURONS)
            {
                bail!(
                    "--neurons: each count must be within [1, {}]",
                    crate::engine::MAX_NEURONS
                );
            }
            let kinds: Vec<crate::engine::EngineKind> = if engine.is_empty() {
                let mut k = vec![crate::engine::EngineKind::Cpu];
                if crate::engine::gpu::hardware_adapter().is_some() {
                    k.push(crate::engine::EngineKind::Gpu);
                }
                k
            } else {
                engine
                    .iter()
                    .map(|e| match e.as_str() {
                        "cpu" => Ok(crate::engine::EngineKind::Cpu),
                        "gpu" => Ok(crate::engine::EngineKind::Gpu),
                        other => Err(anyhow::anyhow!("--engine {other}: use cpu and/or gpu")),
                    })
                    .collect::<Result<_>>()?
            };
            let path = scene.unwrap_or_else(|| PathBuf::from(crate::scene::DEFAULT_SCENE_PATH));
            let loaded = load(Some(&path), &scene_args)?;
            let rows =
                crate::commands::bench::bench(&loaded, &neurons, &kinds, duration, &mut |l| {
                    note(l)
                })?;
            if json {
                stdout(&format!("{}\n", serde_json::to_string_pretty(&rows)?))?;
            } else {
                let mut t = String::from(
                    "engine   neurons    synapses  build s   steps/s   x real time  syn events/s  rate Hz\n",
                );
                for r in &rows {
                    t.push_str(&format!(
                        "{:<6} {:>9} {:>11} {:>8.2} {:>9.0} {:>12.2} {:>13.3e} {:>8.2}\n",
                        r.engine,
                        r.neurons,
                        r.synapses,
                        r.build_seconds,
                        r.steps_per_s,
                        r.realtime_factor,
                        r.synaptic_events_per_s,
                        r.mean_rate_hz
                    ));
                    if let Some(s) = &r.stage_seconds_per_bio_s {
                        t.push_str(&format!(
                            "       per simulated s: inject {:.4} s, integrate {:.4} s, deliver {:.4} s, readout {:.4} s\n",
                            s.inject, s.integrate, s.deliver, s.readout
                        ));
                    }
                }
                stdout(&t)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Loop {
            scene,
            culture,
            engine,
            arm,
            can,
            can_log,
            camera,
            duration,
            fast,
            record,
            plots,
            live,
            summary,
            scene_args,
        } => {
            let args = with_engine(&scene_args, engine.as_deref(), duration)?;
            let arm = arm
                .map(|a| {
                    <crate::scene::ArmDriver as clap::ValueEnum>::from_str(&a, false)
                        .map_err(|_| anyhow::anyhow!("--arm {a}: use sim, manus-sim or manus"))
                })
                .transpose()?;
            let loaded = load(Some(&scene), &args)?;
            let names = crate::culture::layout_for(&loaded)?
                .electrodes
                .iter()
                .map(|e| e.name.clone())
                .collect::<Vec<_>>();
            let mut sinks: Vec<Box<dyn crate::io::record::Sink>> = Vec::new();
            if let Some(p) = &record {
                sinks.push(Box::new(crate::io::record::Recorder::create(p, &names)?));
            }
            if let Some(addr) = &live {
                let server = crate::io::live::LiveServer::start(addr, &names)?;
                note(&format!(
                    "live: Foxglove WebSocket server on ws://{}",
                    server.local_addr()
                ));
                sinks.push(Box::new(server));
            }
            let opts = crate::commands::closed_loop::LoopOptions {
                culture,
                duration_s: duration,
                fast,
                arm,
                arm_options: crate::drivers::ArmOptions {
                    can,
                    can_log,
                    realtime: !fast,
                },
                camera,
                sinks,
                stop: Some(stop_on_signal()),
                plots,
            };
            let s = crate::commands::closed_loop::run_loop(&loaded, opts, &mut |line| note(line))?;
            note(&format!(
                "loop ran {:.1} s ({}) in {:.2} s: {} frames, {} commands, camera at {:.1}°, \
                 target at {:.1}° (error {:.1}°), {} deadline misses",
                s.bio_seconds,
                s.mode,
                s.wall_seconds,
                s.frames,
                s.backend.commands.len(),
                s.final_camera_azimuth_deg,
                s.target_azimuth_deg,
                s.tracking_error_deg,
                s.realtime.deadline_misses
            ));
            write_summary(&s, summary.as_deref())?;
            if let Some(f) = &s.arm_fault {
                note(&format!("the arm faulted and stopped moving: {f}"));
            }
            Ok(if s.interrupted {
                note(&format!(
                    "interrupted after {:.3} s; the arm was stopped and the files are complete",
                    s.bio_seconds
                ));
                ExitCode::from(1)
            } else if s.arm_fault.is_some() {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Arm(args) => arm::main(&args),
        Command::Devices { json, scene_args } => {
            no_scene_args("devices", &scene_args)?;
            let list = crate::engine::gpu::list_adapters();
            if json {
                stdout(&format!("{}\n", serde_json::to_string_pretty(&list)?))?;
            } else if list.is_empty() {
                stdout(
                    "no GPU adapters (on Linux without a GPU, install mesa-vulkan-drivers for llvmpipe)\n",
                )?;
            } else {
                let mut text = String::new();
                for (i, a) in list.iter().enumerate() {
                    text.push_str(&format!(
                        "{i}: {} [{} {}] driver {} {}\n   shader_int64 {}, passthrough_shaders {} (strict float: {}), max storage binding {} MiB, max buffer {} MiB\n",
                        a.name,
                        a.backend,
                        a.device_type,
                        a.driver,
                        a.driver_info,
                        a.shader_int64,
                        a.passthrough_shaders,
                        if a.passthrough_shaders && a.backend == "Vulkan" { "yes" } else { "no" },
                        a.max_storage_buffer_binding_size >> 20,
                        a.max_buffer_size >> 20
                    ));
                }
                stdout(&text)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Scene { scene, scene_args } => {
            let loaded = load(scene.as_deref(), &scene_args)?;
            stdout(&loaded.to_toml())?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A flag raised by Ctrl-C or SIGTERM: the run finishes its batch, writes its files and stops.
fn stop_on_signal() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    // A second handler cannot be installed; the first one already raises a flag.
    let _ = ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed));
    stop
}

/// The scene overrides of `run`/`loop` with `--engine` as `run.engine`, after checking
/// `--engine` and `--duration`.
fn with_engine(args: &SceneArgs, engine: Option<&str>, duration: Option<f64>) -> Result<SceneArgs> {
    let mut args = args.clone();
    if let Some(e) = engine {
        parse_engine(e)?;
        args.set.push(format!("run.engine={e}"));
    }
    if let Some(d) = duration
        && !(d > 0.0 && d.is_finite() && d <= 1e7)
    {
        bail!("--duration {d}: must be a positive number of seconds");
    }
    Ok(args)
}

/// A summary as pretty JSON, to `path` or stdout.
fn write_summary(summary: &impl serde::Serialize, path: Option<&Path>) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)? + "\n";
    match path {
        Some(p) => std::fs::write(p, json).with_context(|| format!("cannot write {}", p.display())),
        None => stdout(&json),
    }
}

/// `--set`/`--seed` have no scene to apply to in this command: say so instead of ignoring them.
fn no_scene_args(command: &str, args: &SceneArgs) -> Result<()> {
    if !args.set.is_empty() || args.seed.is_some() {
        bail!("`{command}` reads no scene: --set and --seed do not apply to it");
    }
    Ok(())
}

/// `cpu`, `gpu` or `auto`.
pub fn parse_engine(s: &str) -> Result<crate::scene::EngineChoice> {
    use crate::scene::EngineChoice;
    Ok(match s {
        "cpu" => EngineChoice::Cpu,
        "gpu" => EngineChoice::Gpu,
        "auto" => EngineChoice::Auto,
        other => bail!("--engine {other}: use auto, gpu or cpu"),
    })
}

/// Load and validate a scene with the command line's overrides.
pub fn load(path: Option<&Path>, args: &SceneArgs) -> Result<LoadedScene> {
    Ok(scene::load_scene(path, &args.set, args.seed)?)
}

/// Write to stdout; a closed pipe (`culturesim info X | head`) is not an error.
fn stdout(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

/// One line on stderr; a closed stderr is ignored rather than a panic.
fn note(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}
