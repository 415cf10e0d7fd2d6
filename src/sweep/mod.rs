//! Sweeps: one scene run over many points (a grid of scene keys, or an explicit list), on this
//! machine in parallel or as a Slurm array job, with one table of results.
//!
//! The sweep file is TOML with `deny_unknown_fields` (see the README's "Sweeps" section for the
//! reference): `scene`, `command` (`run` or `loop`, the loop always `--fast`), `out`, `columns`
//! (summary keys, dotted for nested ones), `outputs` (`lvm`, `mcap`, `plots`), `timeout_s`, a
//! `[set]` table of fixed overrides and either a `[grid]` (Cartesian product) or `[[points]]`.
//! [`Sweep::load`] refuses a file that cannot be valid at all — an unknown key, a swept key that
//! is not a scene key, an empty grid, a `[set]` the scene rejects — naming the key and its line,
//! before anything runs. A bad *value* at one point is that point's failure, found when it runs.
//!
//! Contents of `OUT`: `points/<K>/` per point (`summary.json`, `point.json`, `failed.json`,
//! `log.txt`, and the outputs asked for), `results.csv`, and for Slurm `sweep.sbatch` and
//! `slurm/`. [`points`] numbers the points, [`exec`] runs one in this process, [`local`] runs
//! many as child processes, [`slurm`] submits and waits, [`table`] writes `results.csv`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

pub mod exec;
pub mod local;
pub mod points;
pub mod slurm;
pub mod table;

pub use points::Point;

use crate::scene::SceneError;

/// Why a sweep could not be loaded or run. [`SweepError::is_bad_input`] tells the sweep file's
/// own faults (exit 2) from faults of running it.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error(transparent)]
    Read(#[from] crate::files::input::InputError),
    #[error("{location}: {message}")]
    Parse { location: String, message: String },
    /// A key of the sweep file that cannot be valid; `line` is where it is written.
    #[error("{location}{}: {key}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        location: String,
        line: Option<usize>,
        key: String,
        message: String,
    },
    #[error("the sweep's scene with its [set] is not valid: {0}")]
    Scene(#[source] SceneError),
    #[error("point {point}: {message}")]
    Point { point: usize, message: String },
    /// Another process runs the point now (another sweep of the same file into the same `out`).
    #[error(
        "point {point} is being run by another culturesim process{} (another sweep into the same \
         out folder); it is left to that one",
        holder.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    Busy { point: usize, holder: Option<u32> },
    #[error("{what} {}: {error}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("writing {}: {error}", path.display())]
    Csv { path: PathBuf, error: csv::Error },
    #[error("slurm: {0}")]
    Slurm(String),
}

impl SweepError {
    /// The sweep file itself is at fault (nothing ran): exit code 2.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            SweepError::Read(_)
                | SweepError::Parse { .. }
                | SweepError::Invalid { .. }
                | SweepError::Scene(_)
        )
    }
}

/// What each point runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SweepCommand {
    /// `culturesim run`: the scene's schedule, headless.
    #[default]
    Run,
    /// `culturesim loop --fast`: the closed loop as fast as possible.
    Loop,
}

/// Files a point writes besides its summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Output {
    /// `pad_voltages.lvm` (`run` only).
    Lvm,
    /// `recording.mcap`.
    Mcap,
    /// `plots/`.
    Plots,
}

/// The sweep file as written (plain serde data; tables are flattened in [`points`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    scene: String,
    #[serde(default)]
    command: SweepCommand,
    out: String,
    #[serde(default)]
    columns: Vec<String>,
    #[serde(default)]
    outputs: Vec<Output>,
    timeout_s: Option<f64>,
    gpu_batch: Option<i64>,
    #[serde(default)]
    set: toml::Table,
    grid: Option<toml::Table>,
    points: Option<Vec<toml::Table>>,
}

/// A validated sweep: every path resolved, every point numbered.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The sweep file, absolute.
    pub file: PathBuf,
    /// The scene file, absolute.
    pub scene: PathBuf,
    pub command: SweepCommand,
    /// The output folder, absolute.
    pub out: PathBuf,
    /// Summary keys of the table, dotted.
    pub columns: Vec<String>,
    pub outputs: Vec<Output>,
    /// Wall-clock limit of one point (of one GPU batch of points), s.
    pub timeout_s: Option<f64>,
    /// Points packed into one GPU engine where `run.engine` is `gpu` (1: each on its own).
    pub gpu_batch: usize,
    /// The `[set]` overrides as `KEY=VALUE`, applied before each point's own.
    pub sets: Vec<String>,
    /// The swept keys, in the file's order (the table's columns after `point`).
    pub keys: Vec<String>,
    /// Every point, numbered 0…N−1.
    pub points: Vec<Point>,
}

impl Sweep {
    /// Read and validate a sweep file (module doc: what is refused here).
    pub fn load(path: &Path) -> Result<Sweep, SweepError> {
        let text = crate::files::input::read_text(path, "sweep file")?;
        let file = std::path::absolute(path).map_err(|error| {
            SweepError::Read(crate::files::input::InputError::Io {
                what: "sweep file",
                path: path.to_path_buf(),
                error,
            })
        })?;
        Sweep::parse(&text, &file)
    }

    /// Validate sweep text as if read from `file` (absolute; relative paths resolve against
    /// its folder).
    pub fn parse(text: &str, file: &Path) -> Result<Sweep, SweepError> {
        let location = file.display().to_string();
        let raw: SweepFile = toml::from_str(text).map_err(|e| SweepError::Parse {
            location: location.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let doc = toml_edit::Document::parse(text).map_err(|e| SweepError::Parse {
            location: location.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let spans = points::Spans { text, doc: &doc };
        let invalid = |key: &str, message: String| SweepError::Invalid {
            location: location.clone(),
            line: spans.line(key),
            key: key.to_string(),
            message,
        };
        let base = file.parent().unwrap_or(Path::new("/"));
        let resolve = |p: &str| {
            let p = Path::new(p);
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        };
        if raw.out.trim().is_empty() {
            return Err(invalid("out", "must name a folder".into()));
        }
        let out = resolve(&raw.out);
        if let Some(file) = out
            .ancestors()
            .find(|a| std::fs::metadata(a).is_ok_and(|m| !m.is_dir()))
        {
            return Err(invalid(
                "out",
                format!(
                    "{} is a file, not a folder: `out` names the folder the points' results go \
                     in",
                    file.display()
                ),
            ));
        }
        let scene = resolve(&raw.scene);
        let scene_text = crate::files::input::read_text(&scene, "scene file")
            .map_err(|e| invalid("scene", e.to_string()))?;
        if let Some(t) = raw.timeout_s
            && !(t > 0.0 && t.is_finite())
        {
            return Err(invalid(
                "timeout_s",
                format!("{t}: must be positive seconds"),
            ));
        }
        let gpu_batch = match raw.gpu_batch {
            None => 1,
            Some(k) if (1..=MAX_GPU_BATCH as i64).contains(&k) => k as usize,
            Some(k) => {
                return Err(invalid(
                    "gpu_batch",
                    format!(
                        "{k}: cultures per GPU engine, from 1 to {MAX_GPU_BATCH} (the adapter's \
                         buffer limits may allow fewer)"
                    ),
                ));
            }
        };
        if raw.command == SweepCommand::Loop && raw.outputs.contains(&Output::Lvm) {
            return Err(invalid(
                "outputs",
                "`lvm` is written by `run` only; `loop` records with `mcap`".into(),
            ));
        }
        for (i, c) in raw.columns.iter().enumerate() {
            if c.is_empty() || c.split('.').any(str::is_empty) {
                return Err(invalid(
                    &format!("columns.{i}"),
                    format!("{c:?}: a summary key, dotted for nested ones"),
                ));
            }
            if table::FIXED_COLUMNS.contains(&c.as_str()) {
                return Err(invalid(
                    &format!("columns.{i}"),
                    format!(
                        "{c:?} is always a column of results.csv ({}): leave it out",
                        table::FIXED_COLUMNS.join(", ")
                    ),
                ));
            }
            if let Some(j) = raw.columns[..i].iter().position(|d| d == c) {
                return Err(invalid(
                    &format!("columns.{i}"),
                    format!("{c:?} is given twice (also columns.{j})"),
                ));
            }
        }
        let sets = points::flatten_sets(&raw.set, &spans)
            .map_err(|(key, message)| invalid(&key, message))?
            .into_iter()
            .map(|(k, v)| points::set_arg(&k, &v))
            .collect::<Vec<_>>();
        let scene_location = scene.display().to_string();
        crate::scene::parse_scene_text(&scene_text, &scene_location, &sets, None).map_err(|e| {
            match &e {
                SceneError::BadSet { arg, message } => {
                    let key = arg.split_once('=').map_or(arg.as_str(), |(k, _)| k);
                    invalid(&format!("set.{key}"), message.clone())
                }
                _ => SweepError::Scene(e),
            }
        })?;
        let (keys, points) = points::expand(raw.grid.as_ref(), raw.points.as_deref(), &spans)
            .map_err(|(key, message)| invalid(&key, message))?;
        // A swept key is a column of its own already.
        if let Some((i, c)) = raw
            .columns
            .iter()
            .enumerate()
            .find(|(_, c)| keys.contains(c))
        {
            return Err(invalid(
                &format!("columns.{i}"),
                format!(
                    "{c:?} is a swept key, a column of results.csv already (after `point`): \
                     leave it out"
                ),
            ));
        }
        let from_grid = raw.grid.is_some();
        points::check_keys(
            &keys,
            &points,
            &scene_text,
            &scene_location,
            &sets,
            from_grid,
        )
        .map_err(|(key, message)| invalid(&key, message))?;
        Ok(Sweep {
            file: file.to_path_buf(),
            scene,
            command: raw.command,
            out,
            columns: raw.columns,
            outputs: raw.outputs,
            timeout_s: raw.timeout_s,
            gpu_batch,
            sets,
            keys,
            points,
        })
    }

    /// `OUT/points/<K>/`.
    pub fn point_dir(&self, point: usize) -> PathBuf {
        self.out.join("points").join(point.to_string())
    }

    /// The `--set` overrides of one point: the sweep's `[set]`, then the point's own values.
    pub fn point_sets(&self, point: &Point) -> Vec<String> {
        let mut sets = self.sets.clone();
        sets.extend(point.sets(&self.keys));
        sets
    }

    /// The point numbered `k`.
    pub fn point(&self, k: usize) -> Result<&Point, SweepError> {
        self.points.get(k).ok_or_else(|| SweepError::Point {
            point: k,
            message: format!("no such point: the sweep has {}", self.points.len()),
        })
    }

    /// The points named on the command line (`--point A,B,…`): each exists and none is given
    /// twice. They run as [`Sweep::units`] packs them: in GPU batches only where the sweep's
    /// `gpu_batch` and each point's `run.engine = "gpu"` say so, one after another otherwise.
    pub fn check_unit(&self, unit: &[usize]) -> Result<(), SweepError> {
        for (i, &k) in unit.iter().enumerate() {
            self.point(k)?;
            if unit[..i].contains(&k) {
                return Err(SweepError::Point {
                    point: k,
                    message: "given twice (each point of a batch runs once)".into(),
                });
            }
        }
        Ok(())
    }

    /// The points whose `summary.json` is complete (for this point's values).
    pub fn done(&self) -> Vec<bool> {
        self.points.iter().map(|p| exec::is_done(self, p)).collect()
    }

    /// The float mode of point `k` where its scene loads and runs on the GPU
    /// (`run.engine = "gpu"`), else `None`.
    pub fn gpu_float_of(&self, k: usize) -> Option<crate::scene::GpuFloat> {
        let p = self.point(k).ok()?;
        let loaded = crate::scene::load_scene(Some(&self.scene), &self.point_sets(p), None).ok()?;
        let run = &loaded.scene.run;
        (run.engine == crate::scene::EngineChoice::Gpu).then_some(run.gpu_float)
    }

    /// The `pending` points as units of work, each run by one process: with `gpu_batch = K`,
    /// points whose scene runs on the GPU (`run.engine = "gpu"`) are packed K at a time (in
    /// order, those with the same `run.gpu_float` together), every other point alone (one whose
    /// scene does not load fails alone, with its own error).
    pub fn units(&self, pending: &[usize]) -> Vec<Vec<usize>> {
        use crate::scene::GpuFloat;
        if self.gpu_batch <= 1 {
            return pending.iter().map(|&k| vec![k]).collect();
        }
        let mut units = Vec::new();
        let mut open: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        for &k in pending {
            match self.gpu_float_of(k) {
                None => units.push(vec![k]),
                Some(mode) => {
                    let group = &mut open[(mode == GpuFloat::Relaxed) as usize];
                    group.push(k);
                    if group.len() == self.gpu_batch {
                        units.push(std::mem::take(group));
                    }
                }
            }
        }
        units.extend(open.into_iter().filter(|g| !g.is_empty()));
        units
    }
}

/// Most points one GPU engine may take (`gpu_batch`).
pub const MAX_GPU_BATCH: usize = 4096;
