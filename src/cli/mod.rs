//! The command line: raw flags ([`args`], clap) → a validated scene → the library's commands.
//! `main` is a thin shell around [`main`] here; each command's handler is a small function in
//! `culture_cmds` (build, info, scene), `sim_cmds` (run, replay, loop) or `tool_cmds`
//! (neuron, bench, devices), and [`arm`] (Manus bring-up).
//!
//! Exit codes: 0 success · 1 the run completed but something it reports went wrong · 2 bad input
//! or failure to start (clap's usage errors are 2 as well).

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::Parser;

pub mod args;
pub mod arm;
mod culture_cmds;
mod sim_cmds;
pub mod sweep_cmd;
mod tool_cmds;

pub use args::{Cli, Command, OutputArgs, SceneArgs};

use crate::scene::{self, LoadedScene};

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
        Command::Build(a) => culture_cmds::build(a),
        Command::Info(a) => culture_cmds::info(a),
        Command::Scene(a) => culture_cmds::scene(a),
        Command::Run(a) => sim_cmds::run(a),
        Command::Replay(a) => sim_cmds::replay(a),
        Command::Loop(a) => sim_cmds::closed_loop(a),
        Command::Neuron(a) => tool_cmds::neuron(a),
        Command::Bench(a) => tool_cmds::bench(a),
        Command::Devices(a) => tool_cmds::devices(a),
        Command::Arm(a) => arm::main(&a),
        Command::Sweep(a) => sweep_cmd::sweep(a),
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

/// A summary as pretty JSON, to `path` (atomically: an existing file stays as it was if the
/// write fails) or stdout.
fn write_summary(summary: &impl serde::Serialize, path: Option<&Path>) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)? + "\n";
    match path {
        Some(p) => {
            crate::files::write_atomically(p, |w| std::io::Write::write_all(w, json.as_bytes()))
                .with_context(|| format!("--summary: cannot write {}", p.display()))
        }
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
