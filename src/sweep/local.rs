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
//! reaches them too, and they stop without a summary), and the sweep reports what is done. A
//! point past its `timeout_s` gets SIGTERM (it stops as on Ctrl-C), then SIGKILL after a few
//! seconds; whatever temporary files it left (named by its process id) are removed.
//!
//! Two sweeps of one file into one `out` at once share the work: a point the other one runs
//! (locked, see [`super::exec`]) is put off, then waited for, and run here only if the other
//! did not finish it; both end with every point done and the same table.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use super::exec::is_done;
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
    /// Points another process (another sweep into the same `out`) ran while this one waited.
    pub done_elsewhere: usize,
    /// `(point, why)` of the points that failed.
    pub failed: Vec<(usize, String)>,
    /// Points not started because the sweep was stopped.
    pub not_started: usize,
    pub wall_seconds: f64,
}

impl LocalReport {
    /// The report of a run of `pending` points (`skipped` were done before): `ran` here,
    /// `done_elsewhere` by another process, `failed` (sorted here), since `started`.
    fn of(
        skipped: usize,
        pending: usize,
        ran: usize,
        done_elsewhere: usize,
        mut failed: Vec<(usize, String)>,
        started: Instant,
    ) -> LocalReport {
        failed.sort();
        LocalReport {
            skipped,
            ran,
            done_elsewhere,
            failed,
            not_started: pending.saturating_sub(ran + done_elsewhere),
            wall_seconds: started.elapsed().as_secs_f64(),
        }
    }
}

/// How long a point past its `timeout_s` has, after SIGTERM, to finish its files before it is
/// killed.
const GRACE: Duration = Duration::from_secs(5);

/// Run every point that is not done, `opts.jobs` at once; `notice` gets a line per failure.
///
/// A unit another process runs now (its points locked: see [`super::exec`]) is put off to the
/// end, and then waited for: if that process finished it, it is done; if not (it failed, or was
/// stopped), it is run here.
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
    let put_off: Mutex<Vec<&Vec<usize>>> = Mutex::new(Vec::new());
    let failed = Mutex::new(Vec::new());
    let ran = AtomicUsize::new(0);
    let elsewhere = AtomicUsize::new(0);
    let stopped = || {
        opts.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    };
    let busy = |unit: &[usize]| unit.iter().any(|&k| super::exec::is_busy(sweep, k));
    std::thread::scope(|scope| {
        for _ in 0..opts.jobs.clamp(1, units.len().max(1)) {
            scope.spawn(|| {
                loop {
                    if stopped() {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let unit = match units.get(i) {
                        Some(unit) if busy(unit) => {
                            if let Ok(mut p) = put_off.lock() {
                                p.push(unit);
                            }
                            continue;
                        }
                        Some(unit) => unit,
                        None => match put_off.lock().ok().and_then(|mut p| p.pop()) {
                            Some(unit) => unit,
                            None => break,
                        },
                    };
                    loop {
                        // Wait for another process to let go of the unit; then run what it
                        // did not finish.
                        while busy(unit) && !stopped() {
                            std::thread::sleep(POLL * 5);
                        }
                        if stopped() {
                            break;
                        }
                        let todo: Vec<usize> = unit
                            .iter()
                            .copied()
                            .filter(|&k| sweep.point(k).is_ok_and(|p| !is_done(sweep, p)))
                            .collect();
                        let finished = unit.len() - todo.len();
                        if finished > 0 {
                            elsewhere.fetch_add(finished, Ordering::Relaxed);
                            bar.inc(finished as u64);
                        }
                        if todo.is_empty() {
                            break;
                        }
                        match run_child(sweep, &todo, opts) {
                            Child::Busy => continue,
                            Child::Ended(failures) => {
                                ran.fetch_add(todo.len(), Ordering::Relaxed);
                                for (k, why) in failures {
                                    super::exec::record_failure(sweep, k, &why);
                                    notice(&format!("point {k} failed: {why}"));
                                    if let Ok(mut f) = failed.lock() {
                                        f.push((k, why));
                                    }
                                }
                                bar.inc(todo.len() as u64);
                                break;
                            }
                        }
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    Ok(LocalReport::of(
        skipped,
        pending.len(),
        ran.into_inner(),
        elsewhere.into_inner(),
        failed.into_inner().unwrap_or_default(),
        started,
    ))
}

/// How a child ended.
enum Child {
    /// It ran: `(point, why)` for each of its points that did not end with a complete summary.
    Ended(Vec<(usize, String)>),
    /// Another process holds one of its points: it ran nothing.
    Busy,
}

/// Run one unit (a point, or a GPU batch of points) as a child process.
fn run_child(sweep: &Sweep, unit: &[usize], opts: &LocalOptions) -> Child {
    let all = |why: String| Child::Ended(unit.iter().map(|&k| (k, why.clone())).collect());
    let Some(&first) = unit.first() else {
        return Child::Ended(Vec::new());
    };
    for &k in unit {
        let dir = sweep.point_dir(k);
        if let Err(e) = std::fs::create_dir_all(&dir) {
            return all(format!("cannot create {}: {e}", dir.display()));
        }
    }
    // The child writes its own log: appended to, so that a child refused as busy does not
    // empty the log of the process that holds the point. `log.txt` starts afresh per run
    // (the child empties it once it holds the point).
    let log_path = sweep.point_dir(first).join("log.txt");
    let log = match std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
    {
        Ok(f) => f,
        Err(e) => return all(format!("cannot open {}: {e}", log_path.display())),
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
            let how = stop_child(&mut child);
            // What it could not finish: its temporary files, by its process id.
            for &k in unit {
                crate::files::remove_temporaries(&sweep.point_dir(k), child.id());
            }
            return all(format!("timed out after {limit} s (timeout_s), {how}"));
        }
        std::thread::sleep(POLL);
    };
    if status.code() == Some(i32::from(super::exec::BUSY_EXIT)) {
        return Child::Busy;
    }
    let mut failures = Vec::new();
    for &k in unit {
        let Ok(point) = sweep.point(k) else {
            failures.push((k, "no such point".to_string()));
            continue;
        };
        if is_done(sweep, point) {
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
    Child::Ended(failures)
}

/// Stop a child past its time: SIGTERM (it stops as on Ctrl-C, finishing its files), then
/// SIGKILL if it has not ended after [`GRACE`]; how it ended.
fn stop_child(child: &mut std::process::Child) -> &'static str {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    if let Ok(pid) = i32::try_from(child.id())
        && kill(Pid::from_raw(pid), Signal::SIGTERM).is_ok()
    {
        let asked = Instant::now();
        while asked.elapsed() < GRACE {
            if let Ok(Some(_)) = child.try_wait() {
                return "stopped";
            }
            std::thread::sleep(POLL);
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    "killed"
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

/// Run every point that is not done in this process, `jobs` units at once on threads of their
/// own (what the Python package's `sweep` does, where no `culturesim` binary need be
/// installed). Each unit runs under its points' locks, as a child would; a unit another
/// process holds is left to it. `timeout_s` is not enforced here: a thread cannot be killed.
pub fn run_here(
    sweep: &Sweep,
    jobs: usize,
    stop: Option<Arc<AtomicBool>>,
    notice: &(dyn Fn(&str) + Sync),
) -> Result<LocalReport, SweepError> {
    let done = sweep.done();
    let pending: Vec<usize> = (0..sweep.points.len()).filter(|&k| !done[k]).collect();
    let skipped = sweep.points.len() - pending.len();
    let units = sweep.units(&pending);
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let failed = Mutex::new(Vec::new());
    let ran = AtomicUsize::new(0);
    let elsewhere = AtomicUsize::new(0);
    let stopped = || stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed));
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, units.len().max(1)) {
            scope.spawn(|| {
                while !stopped() {
                    let Some(unit) = units.get(next.fetch_add(1, Ordering::Relaxed)) else {
                        break;
                    };
                    let mut log = |l: &str| notice(l);
                    match super::exec::run_unit(sweep, unit, stop.clone(), &mut log) {
                        Err(SweepError::Busy { .. }) => {
                            elsewhere.fetch_add(unit.len(), Ordering::Relaxed);
                        }
                        result => {
                            ran.fetch_add(unit.len(), Ordering::Relaxed);
                            if let Err(e) = result {
                                notice(&format!("points {unit:?}: {e}"));
                            }
                            for &k in unit {
                                let ok = sweep.point(k).is_ok_and(|p| is_done(sweep, p));
                                if !ok && let Ok(mut f) = failed.lock() {
                                    f.push((k, "see its failed.json".to_string()));
                                }
                            }
                        }
                    }
                }
            });
        }
    });
    Ok(LocalReport::of(
        skipped,
        pending.len(),
        ran.into_inner(),
        elsewhere.into_inner(),
        failed.into_inner().unwrap_or_default(),
        started,
    ))
}
