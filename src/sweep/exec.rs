//! One point, run in this process (`culturesim sweep FILE --point K`, what the local runner's
//! children and each Slurm task run), and the test of whether a point is done.
//!
//! Files in `OUT/points/<K>/`, each written atomically (a temporary file renamed over the
//! target): `point.json` first (the point's number, its values, its `--set` overrides, and
//! `SLURM_ARRAY_JOB_ID`/`SLURM_ARRAY_TASK_ID`/`SLURM_JOB_ID` when Slurm ran it), then
//! `summary.json` (the `run` or `loop` summary, as `culturesim run --summary` writes it) last,
//! so a complete `summary.json` marks the point done; or `failed.json` (`{"point", "error"}`)
//! when the point failed. A run stopped by Ctrl-C or SIGTERM writes no summary (it is not
//! complete) and is run again by the next sweep.
//!
//! **One process per point**: a point is run only under its lock (`OUT/points/<K>/.point.lock`,
//! see [`crate::files::claim::Lock`]), taken before any of its files is touched and held until its
//! summary is written, so two sweeps of one file into one `out` never write one point's files
//! at once. A point whose lock another process holds is refused ([`SweepError::Busy`]; `sweep
//! --point` exits [`BUSY_EXIT`]); the local runner leaves it to that process and waits for it
//! at the end. A rerun point's old `summary.json` and `failed.json` are removed under the lock
//! first, so neither outlives the run that replaces it.

use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde_json::json;

use super::{Output, Point, Sweep, SweepCommand, SweepError};
use crate::commands::closed_loop::{LoopOptions, run_loop};
use crate::commands::run::{RunOptions, run};
use crate::files::claim::Lock;
use crate::files::write_atomically;
use crate::io::record::{Recorder, Sink};

/// Exit code of `sweep --point` when another process holds a point (sysexits' `EX_TEMPFAIL`:
/// try again later).
pub const BUSY_EXIT: u8 = 75;

/// The lock file of point `k`.
pub fn lock_path(sweep: &Sweep, k: usize) -> std::path::PathBuf {
    sweep.point_dir(k).join(".point.lock")
}

/// Whether another process runs point `k` now.
pub fn is_busy(sweep: &Sweep, k: usize) -> bool {
    Lock::is_held_elsewhere(&lock_path(sweep, k))
}

/// Lock point `k` for this process (its folder created), or say that another holds it.
fn lock_point(sweep: &Sweep, k: usize) -> Result<Lock, SweepError> {
    let dir = sweep.point_dir(k);
    std::fs::create_dir_all(&dir).map_err(|error| SweepError::Io {
        what: "cannot create",
        path: dir.clone(),
        error,
    })?;
    let path = lock_path(sweep, k);
    match Lock::try_lock(&path) {
        Ok(Some(lock)) => Ok(lock),
        Ok(None) => Err(SweepError::Busy {
            point: k,
            holder: std::fs::read_to_string(&path)
                .ok()
                .and_then(|t| t.trim().parse().ok()),
        }),
        Err(error) => Err(SweepError::Io {
            what: "cannot lock",
            path,
            error,
        }),
    }
}

/// Slurm's variables recorded in `point.json` (proof of where a point ran).
const SLURM_VARS: [&str; 3] = ["SLURM_ARRAY_JOB_ID", "SLURM_ARRAY_TASK_ID", "SLURM_JOB_ID"];

/// `summary.json` of point `K` is complete and `point.json` says it ran with this point's
/// overrides (a point whose values changed in the sweep file is not done).
pub fn is_done(sweep: &Sweep, point: &Point) -> bool {
    let dir = sweep.point_dir(point.index);
    let Some(meta) = read_json(&dir.join("point.json")) else {
        return false;
    };
    let sets = sweep.point_sets(point);
    meta.get("sets") == Some(&json!(sets))
        && read_json(&dir.join("summary.json")).is_some_and(|s| s.is_object())
}

/// A JSON file, `None` if missing or not valid JSON.
pub fn read_json(path: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

/// Write `value` as pretty JSON to `path`, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), SweepError> {
    let io = |error| SweepError::Io {
        what: "cannot write",
        path: path.to_path_buf(),
        error,
    };
    let text =
        serde_json::to_string_pretty(value).map_err(|e| io(std::io::Error::other(e)))? + "\n";
    write_atomically(path, |w| std::io::Write::write_all(w, text.as_bytes())).map_err(io)
}

/// Record a point's failure in `failed.json` (best effort: the caller reports it anyway), from
/// a process that does not hold the point (the local runner, after its child failed): only if
/// no other process runs the point now and it is not done.
pub fn record_failure(sweep: &Sweep, point: usize, message: &str) {
    if let Ok(_lock) = lock_point(sweep, point) {
        let done = sweep.point(point).is_ok_and(|p| is_done(sweep, p));
        if !done {
            write_failure(sweep, point, message);
        }
    }
}

/// `failed.json` of a point this process holds.
fn write_failure(sweep: &Sweep, point: usize, message: &str) {
    let _ = write_json(
        &sweep.point_dir(point).join("failed.json"),
        &json!({"point": point, "error": message}),
    );
}

/// Run the points named by `sweep --point A,B,…` here, once every one of them is this
/// process's (module doc): packed as [`Sweep::units`] packs them, a point alone, or a GPU batch
/// with each point on its own thread with its own culture of the batch and its notices in its
/// own `log.txt`. Every point is run; on failure its `failed.json` says why, and the first
/// failure is returned.
pub fn run_unit(
    sweep: &Sweep,
    unit: &[usize],
    stop: Option<Arc<AtomicBool>>,
    notice: &mut dyn FnMut(&str),
) -> Result<(), SweepError> {
    sweep.check_unit(unit)?;
    // Every point held before any runs: a point another process runs is left to it.
    let _locks = unit
        .iter()
        .map(|&k| lock_point(sweep, k))
        .collect::<Result<Vec<_>, _>>()?;
    // A fresh log per run of a point (the local runner appends this process's stderr to the
    // first point's: emptied here, it goes on at the new end).
    for &k in unit {
        let _ = std::fs::OpenOptions::new()
            .write(true)
            .truncate(true)
            .open(sweep.point_dir(k).join("log.txt"));
    }
    // Batched only as the sweep would batch them (`gpu_batch`, `run.engine = "gpu"`).
    let mut first_error = Ok(());
    for batch in sweep.units(unit) {
        let r = run_batch(sweep, &batch, stop.clone(), notice);
        if first_error.is_ok() {
            first_error = r;
        }
    }
    first_error
}

/// One unit of [`Sweep::units`], its points held by this process.
fn run_batch(
    sweep: &Sweep,
    unit: &[usize],
    stop: Option<Arc<AtomicBool>>,
    notice: &mut dyn FnMut(&str),
) -> Result<(), SweepError> {
    match unit {
        [] => Ok(()),
        [k] => run_point_on(sweep, *k, stop, None, notice),
        _ => {
            let mode = unit
                .iter()
                .find_map(|&k| sweep.gpu_float_of(k))
                .unwrap_or(crate::scene::GpuFloat::Strict);
            let tickets = crate::engine::gpu::lanes::tickets(unit.len(), mode);
            let results: Vec<Result<(), SweepError>> = std::thread::scope(|scope| {
                let handles: Vec<_> = unit
                    .iter()
                    .zip(tickets)
                    .map(|(&k, ticket)| {
                        let stop = stop.clone();
                        scope.spawn(move || {
                            let mut log = PointLog::open(sweep, k);
                            let r =
                                run_point_on(sweep, k, stop, Some(ticket), &mut |l| log.line(l));
                            if let Err(e) = &r {
                                log.line(&format!("error: {e}"));
                            }
                            r
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .zip(unit)
                    .map(|(h, &k)| {
                        h.join().unwrap_or_else(|_| {
                            let message = "its thread panicked".to_string();
                            write_failure(sweep, k, &message);
                            Err(SweepError::Point { point: k, message })
                        })
                    })
                    .collect()
            });
            for (r, &k) in results.iter().zip(unit) {
                if let Err(e) = r {
                    notice(&format!("point {k} failed: {e}"));
                }
            }
            results.into_iter().find(Result::is_err).unwrap_or(Ok(()))
        }
    }
}

/// A point's `log.txt`, appended to (best effort: a log that cannot be written loses lines,
/// not the point).
struct PointLog(Option<std::fs::File>);

impl PointLog {
    fn open(sweep: &Sweep, k: usize) -> PointLog {
        let dir = sweep.point_dir(k);
        let _ = std::fs::create_dir_all(&dir);
        PointLog(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(dir.join("log.txt"))
                .ok(),
        )
    }

    fn line(&mut self, l: &str) {
        if let Some(f) = &mut self.0 {
            let _ = writeln!(f, "{l}");
        }
    }
}

fn run_point_on(
    sweep: &Sweep,
    k: usize,
    stop: Option<Arc<AtomicBool>>,
    gpu_batch: Option<crate::engine::gpu::lanes::Ticket>,
    notice: &mut dyn FnMut(&str),
) -> Result<(), SweepError> {
    let point = sweep.point(k)?;
    // The folder exists: the point's lock is in it.
    let dir = sweep.point_dir(k);
    // Neither an old summary nor an old failure outlives this run.
    let _ = std::fs::remove_file(dir.join("summary.json"));
    let _ = std::fs::remove_file(dir.join("failed.json"));
    let result = run_here(sweep, point, &dir, stop, gpu_batch, notice);
    if let Err(e) = &result {
        let message = match e {
            SweepError::Point { message, .. } => message.clone(),
            e => e.to_string(),
        };
        write_failure(sweep, k, &message);
    }
    result
}

fn run_here(
    sweep: &Sweep,
    point: &Point,
    dir: &Path,
    stop: Option<Arc<AtomicBool>>,
    gpu_batch: Option<crate::engine::gpu::lanes::Ticket>,
    notice: &mut dyn FnMut(&str),
) -> Result<(), SweepError> {
    let k = point.index;
    let fail = |message: String| SweepError::Point { point: k, message };
    let sets = sweep.point_sets(point);
    let loaded = crate::scene::load_scene(Some(&sweep.scene), &sets, None)
        .map_err(|e| fail(e.to_string()))?;
    let wants = |o: Output| sweep.outputs.contains(&o);
    let plots = wants(Output::Plots).then(|| dir.join("plots"));
    let record = wants(Output::Mcap).then(|| dir.join("recording.mcap"));
    let started = std::time::Instant::now();
    let summary = match sweep.command {
        SweepCommand::Run => {
            let opts = RunOptions {
                nwb: None,
                lvm: wants(Output::Lvm).then(|| dir.join("pad_voltages.lvm")),
                stop,
                plots,
                record,
                gpu_batch,
                ..Default::default()
            };
            let s = run(&loaded, &opts, notice).map_err(|e| fail(e.to_string()))?;
            if s.interrupted {
                return Err(fail("interrupted before the end of its run".into()));
            }
            serde_json::to_value(&s)
        }
        SweepCommand::Loop => {
            let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
            if let Some(p) = &record {
                let names =
                    crate::session::channel_names(&loaded).map_err(|e| fail(e.to_string()))?;
                let rec = Recorder::create(p, &names).map_err(|e| fail(e.to_string()))?;
                sinks.push(Box::new(rec));
            }
            let opts = LoopOptions {
                fast: true,
                sinks,
                stop,
                plots,
                gpu_batch,
                ..Default::default()
            };
            let s = run_loop(&loaded, opts, notice).map_err(|e| fail(e.to_string()))?;
            if s.interrupted {
                return Err(fail("interrupted before the end of its loop".into()));
            }
            serde_json::to_value(&s)
        }
    }
    .map_err(|e| fail(format!("summary not serialisable: {e}")))?;
    let mut meta = json!({
        "point": k,
        "values": sweep.keys.iter().zip(&point.values)
            .filter_map(|(key, v)| v.as_ref().map(|v| (key.clone(), json!(v))))
            .collect::<serde_json::Map<_, _>>(),
        "sets": sets,
        "wall_seconds": started.elapsed().as_secs_f64(),
    });
    for var in SLURM_VARS {
        meta[var.to_ascii_lowercase()] = std::env::var(var).map_or(json!(null), |v| json!(v));
    }
    write_json(&dir.join("point.json"), &meta)?;
    write_json(&dir.join("summary.json"), &summary)
}
