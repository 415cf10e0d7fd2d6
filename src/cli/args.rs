//! The command line's raw flags (clap): one `Args` struct per command, choices as `ValueEnum`s
//! of the library's own enums (engine, arm), so a bad value is clap's usage error (exit 2)
//! naming the flag and the values it takes.

use std::path::PathBuf;

use clap::{ArgGroup, Args, Parser, Subcommand};

use crate::engine::EngineKind;
use crate::scene::{ArmDriver, EngineChoice};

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
    /// Seed of every random draw (same as --set run.seed=N, applied last), 0 to 2^63 − 1 (a
    /// scene file holds it as a TOML integer, which is signed 64-bit).
    #[arg(long, value_name = "N", global = true,
          value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    pub seed: Option<u64>,
}

/// What `run` and `replay` write besides their pad voltages.
#[derive(Debug, Args, Clone, Default)]
pub struct OutputArgs {
    /// Write the summary JSON to this file (default: stdout).
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// Write plots (total motion as in Figure 3, raster, pad traces, activation; the burst
    /// figures asdr, raster_bursts, psth) here.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Record every message (dish states, spikes, activation, commands, arm, stimulation,
    /// bursts) to an MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Plate and grow the culture a scene describes and write it to a culture file.
    Build(BuildArgs),
    /// Print the statistics of a culture file, or of the culture a scene file would build.
    Info(InfoArgs),
    /// Run a scene headless, as fast as possible: pad voltages to an LVM file, a summary.
    Run(RunArgs),
    /// Play an LVM recording through the backend as if it came from a culture.
    Replay(ReplayArgs),
    /// Run one isolated, noise-free neuron under constant current and print its spike times.
    Neuron(NeuronArgs),
    /// Benchmark the engines over culture sizes (same density, larger dish).
    Bench(BenchArgs),
    /// List the GPU adapters wgpu sees.
    Devices(DevicesArgs),
    /// Run the closed loop: camera → stimulation → culture → backend → decoder → arm → camera,
    /// paced by the wall clock (or as fast as possible with --fast).
    Loop(LoopArgs),
    /// Bring-up commands for a Manus ARM on a CAN bus: status, fold-out, fold-in, jog.
    Arm(ArmArgs),
    /// Print a scene with every key and default written out, after --set and --seed.
    Scene(PrintSceneArgs),
    /// Run a sweep file's points (a grid or a list of scene keys) here in parallel or as a
    /// Slurm array job, and write their results to one table.
    Sweep(SweepArgs),
}

/// Plate and grow the culture a scene describes and write it to a culture file.
#[derive(Debug, Args)]
pub struct BuildArgs {
    /// Scene file (TOML), e.g. scenes/paper_left_right.toml.
    pub scene: PathBuf,
    /// Culture file to write.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Also draw the culture (adhesion map, cells, connections, electrodes) to a PNG.
    #[arg(long, value_name = "FILE.png")]
    pub map: Option<PathBuf>,
    /// Print the culture's statistics as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Print the statistics of a culture file, or of the culture a scene file would build.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Culture file (from `build`) or scene file (TOML; built in memory, --set/--seed apply).
    pub file: PathBuf,
    /// JSON on stdout instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write every cell to this CSV file: neuron,x_um,y_um,type (µm from the dish's top left;
    /// type exc or inh), one row per neuron in index order.
    #[arg(long, value_name = "FILE.csv")]
    pub cells: Option<PathBuf>,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run a scene headless, as fast as possible: pad voltages to an LVM file, a summary.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scene file (TOML).
    pub scene: PathBuf,
    /// Use this culture file instead of building the scene's culture.
    #[arg(long, value_name = "FILE")]
    pub culture: Option<PathBuf>,
    /// Biological time to simulate, s (default: the scene's schedule).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Engine (same as --set run.engine=...).
    #[arg(long, value_enum)]
    pub engine: Option<EngineChoice>,
    /// Write the 60 pad voltages to this LVM file (volts; a row per ms, or per sample of the extracellular readout).
    #[arg(long, value_name = "FILE.lvm")]
    pub lvm: Option<PathBuf>,
    /// Write every neuron spike to this CSV file: t_ms,neuron (a spike of step n at n + 1 ms).
    #[arg(long, value_name = "FILE.csv")]
    pub spikes: Option<PathBuf>,
    /// Write the run as an NWB 2 file: electrodes, the pad signal, every neuron as a unit,
    /// the stimulation, the drugs and the scene (needs Python 3 with numpy and pynwb).
    #[arg(long, value_name = "FILE.nwb")]
    pub nwb: Option<PathBuf>,
    /// Write the extracellular signal as an Open Ephys binary recording (int16, with its
    /// stimulation TTL lines) in this folder (needs readout.model = "extracellular").
    #[arg(long, value_name = "DIR")]
    pub openephys: Option<PathBuf>,
    /// Write the extracellular recording's ground truth to this JSON file: each electrode's
    /// units and their amplitudes, the units' spike times to the sample, every stimulation
    /// artefact (needs readout.model = "extracellular").
    #[arg(long, value_name = "FILE.json")]
    pub ground_truth: Option<PathBuf>,
    /// Publish the run on Lab Streaming Layer: the electrode signal as stream NAME (µV, the
    /// readout's rate or lsl.signal_rate_hz), NAME-markers (spikes, bursts, stimulation) and
    /// NAME-commands (needs liblsl: CULTURESIM_LIBLSL or the system's).
    #[arg(long, value_name = "NAME")]
    pub lsl: Option<String>,
    /// At the end, write the culture with its weights as they are then (learned under
    /// plasticity.stdp) to this culture file; --culture FILE goes on from them.
    #[arg(long, value_name = "FILE")]
    pub save_culture: Option<PathBuf>,
    #[command(flatten)]
    pub outputs: OutputArgs,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Play an LVM recording through the backend as if it came from a culture.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (channels named by electrode).
    pub lvm: PathBuf,
    /// Scene for the backend and the electrode array (default: the built-in defaults, the
    /// paper's settings).
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// Pace the dish states to the wall clock (1 ms each) instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    #[command(flatten)]
    pub outputs: OutputArgs,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run one isolated, noise-free neuron under constant current and print its spike times.
#[derive(Debug, Args)]
pub struct NeuronArgs {
    /// Neuron type: rs, fs, ib, ch, lts, tc, rz (Izhikevich) or lif.
    #[arg(long = "type", value_name = "TYPE")]
    pub neuron_type: String,
    /// Constant input current (model units; Izhikevich's I).
    #[arg(long, allow_negative_numbers = true)]
    pub current: f32,
    /// Duration, ms (= steps).
    #[arg(long = "duration-ms", value_name = "T")]
    pub duration_ms: u64,
    /// Engine.
    #[arg(long, value_enum, default_value_t = EngineChoice::Cpu)]
    pub engine: EngineChoice,
    /// {"spike_times_ms": [...]} on stdout.
    #[arg(long)]
    pub json: bool,
    /// Plot the membrane voltage to a PNG.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Benchmark the engines over culture sizes (same density, larger dish).
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Scene whose culture is scaled (default: scenes/paper_uniform.toml, the paper's uniformly
    /// plated culture).
    #[arg(long, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// Neuron counts, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1000,10000,100000,1000000"
    )]
    pub neurons: Vec<usize>,
    /// Engines, comma-separated: cpu, gpu (default: cpu, and gpu where a hardware adapter
    /// exists).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub engine: Vec<EngineKind>,
    /// Instead of scaled cultures: K cultures of the scene's own size (seeds run.seed, +1, …),
    /// comma-separated counts, stepped together by one GPU engine (and one after another by
    /// the CPU engine, the baseline, where --engine names it).
    #[arg(
        long,
        value_name = "K",
        value_delimiter = ',',
        conflicts_with = "neurons"
    )]
    pub cultures: Vec<usize>,
    /// Biological seconds simulated per measurement.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
    pub duration: f64,
    /// Untimed warm-up before each measurement: this many biological seconds (whole batches),
    /// so that two builds measure the same stretch of the culture's life (default: batches for
    /// at least 0.5 s of wall time).
    #[arg(long, value_name = "SECONDS")]
    pub warmup: Option<f64>,
    /// JSON list on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// List the GPU adapters wgpu sees.
#[derive(Debug, Args)]
pub struct DevicesArgs {
    /// JSON on stdout.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run the closed loop: camera → stimulation → culture → backend → decoder → arm → camera,
/// paced by the wall clock (or as fast as possible with --fast).
#[derive(Debug, Args)]
pub struct LoopArgs {
    /// Scene file (TOML), e.g. scenes/closed_loop_tracking.toml.
    pub scene: PathBuf,
    /// Use this culture file instead of building the scene's culture.
    #[arg(long, value_name = "FILE")]
    pub culture: Option<PathBuf>,
    /// Engine (default: the scene's run.engine).
    #[arg(long, value_enum)]
    pub engine: Option<EngineChoice>,
    /// Arm: sim (simulated), manus-sim (the Manus driver against its emulator) or manus
    /// (a real arm on --can IFACE); default: the scene's arm.driver.
    #[arg(long, value_enum)]
    pub arm: Option<ArmDriver>,
    /// SocketCAN interface of a real Manus ARM, e.g. can0.
    #[arg(long, value_name = "IFACE")]
    pub can: Option<String>,
    /// Log every CAN frame in candump's log format.
    #[arg(long, value_name = "FILE")]
    pub can_log: Option<PathBuf>,
    /// Camera: sim, dir:PATH (a folder of images) or v4l:DEVICE (needs the v4l feature);
    /// default: the scene's camera.source.
    #[arg(long, value_name = "SPEC")]
    pub camera: Option<String>,
    /// Length, s (default: the scene's loop.duration_s).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// As fast as possible, with the same logic and results as real time.
    #[arg(long)]
    pub fast: bool,
    /// Record every message (dish states, spikes, activation, commands, arm, stimulation,
    /// bursts, camera frames, perception) to an MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Write plots (total motion, raster, pad traces, activation, the burst figures,
    /// tracking) here.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// Serve the running loop over the Foxglove WebSocket protocol.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// Write the summary JSON to this file (default: stdout).
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// Write every neuron spike to this CSV file: t_ms,neuron (a spike of step n at n + 1 ms).
    #[arg(long, value_name = "FILE.csv")]
    pub spikes: Option<PathBuf>,
    /// Write the extracellular signal as an Open Ephys binary recording (int16, with its
    /// stimulation TTL lines) in this folder (needs readout.model = "extracellular").
    #[arg(long, value_name = "DIR")]
    pub openephys: Option<PathBuf>,
    /// Write the extracellular recording's ground truth to this JSON file (needs
    /// readout.model = "extracellular").
    #[arg(long, value_name = "FILE.json")]
    pub ground_truth: Option<PathBuf>,
    /// Publish the run on Lab Streaming Layer: the electrode signal as stream NAME (µV, the
    /// readout's rate or lsl.signal_rate_hz), NAME-markers (spikes, bursts, stimulation) and
    /// NAME-commands (needs liblsl: CULTURESIM_LIBLSL or the system's).
    #[arg(long, value_name = "NAME")]
    pub lsl: Option<String>,
    /// Take stimulation commands (JSON strings: electrodes, amplitude_mv, width_ms or
    /// waveform_mv, at_ms, id) from the LSL marker stream NAME; each is answered on
    /// NAME-OUT-markers of --lsl NAME-OUT.
    #[arg(long, value_name = "NAME")]
    pub lsl_stim: Option<String>,
    /// At the end, write the culture with its weights as they are then (learned under
    /// plasticity.stdp) to this culture file; --culture FILE goes on from them.
    #[arg(long, value_name = "FILE")]
    pub save_culture: Option<PathBuf>,
    /// Where the dish's signal comes from: `sim` (the simulated culture, default) or
    /// `lsl:NAME` (a live multi-channel LSL stream from a real acquisition system, channels
    /// matched to the electrodes by label; the stimulation decisions go out on --lsl's
    /// markers stream, default name culturesim-live).
    #[arg(long, value_name = "SPEC", default_value = "sim")]
    pub source: String,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Print a scene with every key and default written out, after --set and --seed.
#[derive(Debug, Args)]
pub struct PrintSceneArgs {
    /// Scene file (TOML); the built-in defaults when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub scene_args: SceneArgs,
}

/// Run a sweep file's points here in parallel or as a Slurm array job; one table of results.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Sweep file (TOML): the scene, the points (a grid or a list), the table's columns.
    pub file: PathBuf,
    /// Points run at once on this machine, each on one thread (default: the number of cores).
    #[arg(
        long,
        value_name = "N",
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..),
        conflicts_with_all = ["slurm", "collect", "point"]
    )]
    pub jobs: Option<usize>,
    /// Submit the points not yet done as a Slurm array job, wait for it, write the table.
    #[arg(long, conflicts_with_all = ["collect", "point"])]
    pub slurm: bool,
    /// Options for sbatch, split as a shell would, e.g. "--partition=short --mem=2G".
    #[arg(
        long,
        value_name = "ARGS",
        requires = "slurm",
        allow_hyphen_values = true
    )]
    pub slurm_args: Option<String>,
    /// With --slurm: print the job id and return at once (write the table later with --collect).
    #[arg(long, requires = "slurm")]
    pub no_wait: bool,
    /// Write the table from the points that are done; run nothing.
    #[arg(long, conflicts_with = "point")]
    pub collect: bool,
    /// Run point K only, in this process (what each local child and each Slurm task runs);
    /// several, comma-separated, run as one GPU batch (what `gpu_batch` packs).
    #[arg(long, value_name = "K[,K…]", value_delimiter = ',')]
    pub point: Option<Vec<usize>>,
}

/// Arguments of `culturesim arm`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("bus").required(true).args(["can", "emulate"])))]
pub struct ArmArgs {
    /// SocketCAN interface, e.g. can0 (at 250 kbit/s: ip link set can0 type can bitrate 250000).
    #[arg(long, value_name = "IFACE")]
    pub can: Option<String>,
    /// Run against the Manus emulator on an in-memory bus instead of a CAN interface.
    #[arg(long)]
    pub emulate: bool,
    /// With --emulate: pace the emulator by the wall clock (default: simulated time).
    #[arg(long, requires = "emulate")]
    pub realtime: bool,
    /// With --emulate: the emulated arm starts folded.
    #[arg(long, requires = "emulate")]
    pub folded: bool,
    /// With --emulate: the emulated arm shows status CODE (e.g. 0xC4) from SECONDS on
    /// (CODE or CODE@SECONDS).
    #[arg(long, requires = "emulate", value_name = "CODE[@SECONDS]")]
    pub emulate_status: Option<String>,
    /// With --emulate: the emulated arm sends nothing.
    #[arg(long, requires = "emulate")]
    pub silent: bool,
    /// Log every CAN frame sent and received to FILE in candump's log format.
    #[arg(long, global = true, value_name = "FILE")]
    pub can_log: Option<PathBuf>,
    /// Scene whose `[arm]` section sets the yaw speed and limits (default: built-in defaults).
    #[arg(long, global = true, value_name = "SCENE")]
    pub scene: Option<PathBuf>,
    /// How long to wait for the arm (first 0x37F, ready status), s.
    #[arg(long, global = true, value_name = "SECONDS", default_value_t = 2.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub scene_args: SceneArgs,
    #[command(subcommand)]
    pub action: ArmAction,
}

/// What `culturesim arm` does.
#[derive(Debug, Clone, Subcommand)]
pub enum ArmAction {
    /// Print the decoded status, positions and bus counters (replies 0x370: no motion).
    Status,
    /// Unfold the arm: hold 0x375 until it reports 0x81 (keep the arm clear of obstacles).
    FoldOut,
    /// Fold the arm: hold 0x376 until it reports 0x80 (bring it near TU's pre-fold pose first:
    /// J1..J6 = -59, 61, -55, -155, 104, -115.5 deg).
    FoldIn,
    /// Move one axis at SPEED for SECONDS, then stop.
    Jog {
        /// j1..j6 (joint box, deg/s) or x, y, z (mm/s), yaw, pitch, roll (deg/s) (cartesian box).
        axis: String,
        /// Signed speed, deg/s or mm/s; clamped to the protocol maxima and the ceilings.
        #[arg(allow_negative_numbers = true)]
        speed: f64,
        /// Duration, s (0 to 60).
        seconds: f64,
    },
}
