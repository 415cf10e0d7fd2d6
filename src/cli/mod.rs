//! The command line: raw flags (clap) → a validated scene → the library. `main` is a thin shell
//! around [`main`] here.
//!
//! Exit codes: 0 success · 1 the run completed but something it reports went wrong · 2 bad input
//! or failure to start (clap's usage errors are 2 as well).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};

use crate::culture::{self, file, map, stats};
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
        Command::Scene { scene, scene_args } => {
            let loaded = load(scene.as_deref(), &scene_args)?;
            stdout(&loaded.to_toml())?;
            Ok(ExitCode::SUCCESS)
        }
    }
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
