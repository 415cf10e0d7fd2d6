//! Slurm: the sweep as an array job on the cluster's own scheduler.
//!
//! [`write_script`] writes `OUT/sweep.sbatch`: a bash script with `#SBATCH` lines (job name,
//! `--array=0-(M-1)` over the M points not yet done, per-task logs `OUT/slurm/%A_%a.out`,
//! `--time` from `timeout_s`), the list of those points, and a loop that runs
//! `culturesim sweep FILE --point K` for its task's point(s) — one point per task up to
//! [`MAX_ARRAY`] tasks; beyond, task i runs points i, i + MAX_ARRAY, … (Slurm's default
//! `MaxArraySize` is 1001). With `gpu_batch`, an entry of the list is a GPU batch of points
//! (`--point A,B,…`, one task; see [`Sweep::units`]). Each task runs on one thread unless `--cpus-per-task` says more
//! (`RAYON_NUM_THREADS` follows `SLURM_CPUS_PER_TASK`). The binary, the sweep file and `OUT`
//! are absolute paths: they must be on a filesystem the compute nodes share.
//! [`submit`] runs `sbatch --parsable [ARGS] OUT/sweep.sbatch` (options on the command line win
//! over the script's `#SBATCH` lines); [`wait`] polls `squeue` until the job has left it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use super::{Sweep, SweepError};

/// Most tasks in one array job (Slurm's default `MaxArraySize` is 1001).
pub const MAX_ARRAY: usize = 1000;

/// Job states in which the job is still to finish.
const ACTIVE: [&str; 10] = [
    "PENDING",
    "RUNNING",
    "CONFIGURING",
    "COMPLETING",
    "SUSPENDED",
    "REQUEUED",
    "REQUEUE_HOLD",
    "RESIZING",
    "SIGNALING",
    "STAGE_OUT",
];

fn quote(s: &str) -> Result<String, SweepError> {
    shlex::try_quote(s)
        .map(|q| q.into_owned())
        .map_err(|e| SweepError::Slurm(format!("cannot quote {s:?} for the script: {e}")))
}

fn quote_path(p: &Path) -> Result<String, SweepError> {
    quote(
        p.to_str()
            .ok_or_else(|| SweepError::Slurm(format!("{}: not UTF-8", p.display())))?,
    )
}

/// The array job's script for the `pending` points (module doc).
pub fn script(sweep: &Sweep, pending: &[usize], exe: &Path) -> Result<String, SweepError> {
    if pending.is_empty() {
        return Err(SweepError::Slurm("no point left to run".into()));
    }
    // One entry per unit: a point, or a GPU batch of points (`A,B,…`, run by one task).
    let units = sweep.units(pending);
    let tasks = units.len().min(MAX_ARRAY);
    let logs = sweep.out.join("slurm").join("%A_%a.out");
    let cwd = std::env::current_dir().unwrap_or_else(|_| sweep.out.clone());
    let mut s = String::from("#!/bin/bash\n");
    s.push_str("# Written by `culturesim sweep --slurm`: one array task per point not yet done.\n");
    s.push_str("#SBATCH --job-name=culturesim-sweep\n");
    s.push_str(&format!("#SBATCH --array=0-{}\n", tasks - 1));
    s.push_str(&format!("#SBATCH --output={}\n", quote_path(&logs)?));
    s.push_str("#SBATCH --cpus-per-task=1\n");
    if let Some(t) = sweep.timeout_s {
        let per_task = units.len().div_ceil(tasks) as f64;
        let minutes = (t * per_task / 60.0).ceil().max(1.0) as u64;
        s.push_str(&format!("#SBATCH --time={minutes}\n"));
    }
    s.push_str("set -u\n");
    let list: Vec<String> = units
        .iter()
        .map(|u| u.iter().map(usize::to_string).collect::<Vec<_>>().join(","))
        .collect();
    s.push_str(&format!("POINTS=({})\n", list.join(" ")));
    s.push_str("export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"\n");
    s.push_str(&format!("cd {} || exit 1\n", quote_path(&cwd)?));
    s.push_str("status=0\n");
    s.push_str(&format!(
        "for ((i = SLURM_ARRAY_TASK_ID; i < ${{#POINTS[@]}}; i += {tasks})); do\n"
    ));
    s.push_str(&format!(
        "  {} sweep {} --point \"${{POINTS[i]}}\" || status=1\n",
        quote_path(exe)?,
        quote_path(&sweep.file)?
    ));
    s.push_str("done\nexit $status\n");
    Ok(s)
}

/// Write `OUT/sweep.sbatch` and create `OUT/slurm/`; the script's path.
pub fn write_script(sweep: &Sweep, pending: &[usize], exe: &Path) -> Result<PathBuf, SweepError> {
    let text = script(sweep, pending, exe)?;
    let logs = sweep.out.join("slurm");
    std::fs::create_dir_all(&logs).map_err(|error| SweepError::Io {
        what: "cannot create",
        path: logs,
        error,
    })?;
    let path = sweep.out.join("sweep.sbatch");
    crate::files::write_atomically(&path, |w| std::io::Write::write_all(w, text.as_bytes()))
        .map_err(|error| SweepError::Io {
            what: "cannot write",
            path: path.clone(),
            error,
        })?;
    Ok(path)
}

/// `--slurm-args "..."` split as a shell would.
pub fn split_args(args: Option<&str>) -> Result<Vec<String>, SweepError> {
    match args {
        None => Ok(Vec::new()),
        Some(a) => shlex::split(a)
            .ok_or_else(|| SweepError::Slurm(format!("--slurm-args {a:?}: unbalanced quotes"))),
    }
}

/// Submit the script; the job id.
pub fn submit(script: &Path, args: &[String]) -> Result<String, SweepError> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| SweepError::Slurm(format!("cannot run sbatch: {e} (is Slurm installed?)")))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(SweepError::Slurm(format!(
            "sbatch failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    // `--parsable` prints `JOBID` or `JOBID;CLUSTER`.
    let id = stdout.trim().split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(SweepError::Slurm(format!(
            "sbatch printed no job id: {stdout:?}"
        )));
    }
    Ok(id.to_string())
}

/// Whether job `id` still has tasks to run (`squeue`; a job it no longer knows is finished).
pub fn active(id: &str) -> Result<bool, SweepError> {
    let out = Command::new("squeue")
        .args(["-h", "-j", id, "-o", "%T"])
        .output()
        .map_err(|e| SweepError::Slurm(format!("cannot run squeue: {e}")))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        if stderr.contains("Invalid job id") {
            return Ok(false);
        }
        return Err(SweepError::Slurm(format!(
            "squeue failed: {}",
            stderr.trim()
        )));
    }
    Ok(String::from_utf8_lossy(&out.stdout)
        .lines()
        .any(|state| ACTIVE.contains(&state.trim())))
}

/// Wait until job `id` has finished, calling `tick` between polls (for progress); stops early
/// (returning `false`) when `tick` returns `false`.
pub fn wait(id: &str, poll: Duration, tick: &mut dyn FnMut() -> bool) -> Result<bool, SweepError> {
    let mut failures = 0;
    loop {
        match active(id) {
            Ok(false) => return Ok(true),
            Ok(true) => failures = 0,
            // The controller can be briefly unreachable; give it a few polls.
            Err(e) => {
                failures += 1;
                if failures >= 5 {
                    return Err(e);
                }
            }
        }
        if !tick() {
            return Ok(false);
        }
        std::thread::sleep(poll);
    }
}
