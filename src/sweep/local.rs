//! The local runner: `--jobs N` points at once on this machine, each a child process
//! `culturesim sweep FILE --point K` on one thread (with `gpu_batch = K`, a GPU batch of
//! points is one child, `--point A,B,…`, its points on threads of their own sharing one GPU
//! engine; see [`Sweep::units`]).
//!
//! **Why child processes:** a point that crashes, aborts or hangs fails alone (its process
//! dies, the sweep goes on), a `timeout_s` can kill it, and it is exactly what a Slurm task
//! runs. **One thread per point:** each child gets `RAYON_NUM_THREADS=1`, which keeps the CPU
//! engine on the calling thread (rayon's pool has one thread, and the engine starts its
//! spinning helper only where the pool has two or more), so N points use N cores; more points in
//! flight beat splitting one, whose steps are too short to share well. The results do not
//! depend on the thread count (the engine's parity tests pin that). Each child's stderr goes to
//! `OUT/points/<K>/log.txt`.
//!
//! Ctrl-C (or SIGTERM) stops handing out points; those in flight finish (a terminal's Ctrl-C
//! reaches them too, and they stop without a summary), and the sweep reports what is done.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use super::{Sweep, SweepError};

/// How often a worker looks at its child (for the timeout and the progress bar).
const POLL: Duration = Duration::from_millis(20);

/// How to run the points.
#[derive(Debug, Clone)]
pub struct LocalOptions {
    /// Points at once (at least 1).
    pub jobs: usize,
    /// The culturesim binary the children run (normally this one).
    pub exe: PathBuf,
    /// Show a progress bar over points (on a terminal).
    pub progress: bool,
    /// Raised to stop handing out points.
    pub stop: Option<Arc<AtomicBool>>,
}

/// What happened to the points this run started.
#[derive(Debug, Clone, Default)]
pub struct LocalReport {
    /// Points already done before this run (not run again).
    pub skipped: usize,
    pub ran: usize,
    /// `(point, why)` of the points that failed.
    pub failed: Vec<(usize, String)>,
    /// Points not started because the sweep was stopped.
    pub not_started: usize,
    pub wall_seconds: f64,
}

/// Run every point that is not done, `opts.jobs` at once; `notice` gets a line per failure.
pub fn run_local(
    sweep: &Sweep,
    opts: &LocalOptions,
    notice: &(dyn Fn(&str) + Sync),
) -> Result<LocalReport, SweepError> {
    let done = sweep.done();
    let pending: Vec<usize> = (0..sweep.points.len()).filter(|&k| !done[k]).collect();
    let skipped = sweep.points.len() - pending.len();
    let units = sweep.units(&pending);
    let started = Instant::now();
    let bar = progress_bar(opts.progress, sweep.points.len() as u64, skipped as u64);
    let next = AtomicUsize::new(0);
    let failed = Mutex::new(Vec::new());
    let ran = AtomicUsize::new(0);
    let stopped = || {
        opts.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    };
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.clamp(1, units.len().max(1)) {
            scope.spawn(|| {
                loop {
                    if stopped() {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(unit) = units.get(i) else { break };
                    ran.fetch_add(unit.len(), Ordering::Relaxed);
                    for (k, why) in run_child(sweep, unit, opts) {
                        super::exec::record_failure(sweep, k, &why);
                        notice(&format!("point {k} failed: {why}"));
                        if let Ok(mut f) = failed.lock() {
                            f.push((k, why));
                        }
                    }
                    bar.inc(unit.len() as u64);
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut failed = failed.into_inner().unwrap_or_default();
    failed.sort();
    let ran = ran.into_inner().min(pending.len());
    Ok(LocalReport {
        skipped,
        ran,
        failed,
        not_started: pending.len() - ran,
        wall_seconds: started.elapsed().as_secs_f64(),
    })
}

/// Run one unit (a point, or a GPU batch of points) as a child process; `(point, why)` for
/// each of its points that did not end with a complete summary.
fn run_child(sweep: &Sweep, unit: &[usize], opts: &LocalOptions) -> Vec<(usize, String)> {
    let all = |why: String| unit.iter().map(|&k| (k, why.clone())).collect();
    let Some(&first) = unit.first() else {
        return Vec::new();
    };
    for &k in unit {
        let dir = sweep.point_dir(k);
        if let Err(e) = std::fs::create_dir_all(&dir) {
            return all(format!("cannot create {}: {e}", dir.display()));
        }
        // A fresh log per point (a batch's points append their own lines to theirs).
        if k != first {
            let _ = std::fs::File::create(dir.join("log.txt"));
        }
    }
    let log_path = sweep.point_dir(first).join("log.txt");
    let log = match std::fs::File::create(&log_path) {
        Ok(f) => f,
        Err(e) => return all(format!("cannot create {}: {e}", log_path.display())),
    };
    let list: Vec<String> = unit.iter().map(usize::to_string).collect();
    let mut child = match Command::new(&opts.exe)
        .arg("sweep")
        .arg(&sweep.file)
        .arg("--point")
        .arg(list.join(","))
        .env("RAYON_NUM_THREADS", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
    {
        Ok(c) => c,
        Err(e) => return all(format!("cannot start {}: {e}", opts.exe.display())),
    };
    let started = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) => {}
            Err(e) => return all(format!("lost the child process: {e}")),
        }
        if let Some(limit) = sweep.timeout_s
            && started.elapsed().as_secs_f64() > limit
        {
            let _ = child.kill();
            let _ = child.wait();
            return all(format!("timed out after {limit} s (timeout_s), killed"));
        }
        std::thread::sleep(POLL);
    };
    let mut failures = Vec::new();
    for &k in unit {
        let Ok(point) = sweep.point(k) else {
            failures.push((k, "no such point".to_string()));
            continue;
        };
        if super::exec::is_done(sweep, point) {
            continue;
        }
        let dir = sweep.point_dir(k);
        let recorded = super::exec::read_json(&dir.join("failed.json"))
            .and_then(|f| f.get("error")?.as_str().map(str::to_string));
        failures.push((
            k,
            recorded.unwrap_or_else(|| {
                let last = std::fs::read_to_string(&log_path).ok().and_then(|t| {
                    t.lines()
                        .rev()
                        .find(|l| !l.trim().is_empty())
                        .map(str::to_string)
                });
                let how = match status.code() {
                    Some(c) => format!("exited with code {c}"),
                    None => exit_signal(&status),
                };
                match last {
                    Some(line) => format!("{how}: {line}"),
                    None => how,
                }
            }),
        ));
    }
    failures
}

#[cfg(unix)]
fn exit_signal(status: &std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match status.signal() {
        Some(s) => format!("killed by signal {s}"),
        None => "ended without an exit code".into(),
    }
}

#[cfg(not(unix))]
fn exit_signal(_: &std::process::ExitStatus) -> String {
    "ended without an exit code".into()
}

/// A bar over points with an ETA, hidden unless asked for.
fn progress_bar(show: bool, total: u64, done: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} points  {per_sec}  elapsed {elapsed}  eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_position(done);
    b.reset_eta();
    b
}
