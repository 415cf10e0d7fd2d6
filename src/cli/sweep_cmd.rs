//! `culturesim sweep`: load and validate the sweep file (a bad one is exit 2 before anything
//! runs), then run its points locally (`--jobs`) or on Slurm (`--slurm`), or only one point
//! (`--point K`, what the children and the Slurm tasks run; `--point K,L,…` one GPU batch of
//! points), or only write the table
//! (`--collect`). Exit 0 when every point is `ok`, 1 when any failed or is not done.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};

use super::args::SweepArgs;
use super::{note, stdout, stop_on_signal};
use crate::sweep::local::{LocalOptions, run_local};
use crate::sweep::table::{TableReport, write_table};
use crate::sweep::{Sweep, slurm};

/// How often `--slurm` looks at the queue.
const SLURM_POLL: Duration = Duration::from_secs(1);

/// `culturesim sweep`.
pub fn sweep(a: SweepArgs) -> Result<ExitCode> {
    let sweep = Sweep::load(&a.file)?;
    if let Some(unit) = &a.point {
        match sweep.check_unit(unit) {
            Ok(()) => {}
            Err(crate::sweep::SweepError::Point { point, message }) => {
                anyhow::bail!("--point {point}: {message}")
            }
            Err(e) => return Err(e.into()),
        }
        let stop = stop_on_signal();
        return Ok(
            match crate::sweep::exec::run_unit(&sweep, unit, Some(stop), &mut |l| note(l)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e @ crate::sweep::SweepError::Busy { .. }) => {
                    note(&format!("error: {e}"));
                    ExitCode::from(crate::sweep::exec::BUSY_EXIT)
                }
                Err(e) => {
                    note(&format!("error: {e}"));
                    ExitCode::from(1)
                }
            },
        );
    }
    if a.collect {
        return table(&sweep);
    }
    let exe = std::env::current_exe().context("cannot find the culturesim binary")?;
    if a.slurm {
        return on_slurm(&sweep, &a, &exe);
    }
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(usize::from)
            .unwrap_or(1)
    });
    let stop = stop_on_signal();
    let opts = LocalOptions {
        jobs,
        exe,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        stop: Some(stop.clone()),
    };
    let r = run_local(&sweep, &opts, &|l| note(l))?;
    note(&format!(
        "sweep: {} points, {} already done, ran {} in {:.2} s with {} jobs ({} failed)",
        sweep.points.len(),
        r.skipped,
        r.ran,
        r.wall_seconds,
        jobs,
        r.failed.len()
    ));
    if r.done_elsewhere > 0 {
        note(&format!(
            "sweep: {} points were run by another process (another sweep into the same out)",
            r.done_elsewhere
        ));
    }
    if r.not_started > 0 {
        note(&format!(
            "stopped: {} points not started; run the sweep again to resume",
            r.not_started
        ));
    }
    table(&sweep)
}

/// `--slurm`: script, submit, wait (unless `--no-wait`), table.
fn on_slurm(sweep: &Sweep, a: &SweepArgs, exe: &std::path::Path) -> Result<ExitCode> {
    let done = sweep.done();
    let pending: Vec<usize> = (0..sweep.points.len()).filter(|&k| !done[k]).collect();
    if pending.is_empty() {
        note("sweep: every point is done; nothing to submit");
        return table(sweep);
    }
    let args = slurm::split_args(a.slurm_args.as_deref())?;
    let script = slurm::write_script(sweep, &pending, exe)?;
    let id = slurm::submit(&script, &args)?;
    note(&format!(
        "sweep: submitted {} points as Slurm job {id} ({}); task logs in {}",
        pending.len(),
        script.display(),
        sweep.out.join("slurm").display()
    ));
    if a.no_wait {
        stdout(&format!("{id}\n"))?;
        note("sweep: not waiting; write the table with `culturesim sweep FILE --collect`");
        return Ok(ExitCode::SUCCESS);
    }
    let stop = stop_on_signal();
    let finished = slurm::wait(&id, SLURM_POLL, &mut || {
        !stop.load(std::sync::atomic::Ordering::Relaxed)
    })?;
    if !finished {
        note(&format!(
            "stopped waiting; job {id} goes on (scancel {id} to cancel it, --collect for the table)"
        ));
    }
    let code = table(sweep)?;
    Ok(if finished { code } else { ExitCode::from(1) })
}

/// Write the table and report it; exit 1 unless every point is `ok`.
fn table(sweep: &Sweep) -> Result<ExitCode> {
    let TableReport {
        path,
        ok,
        failed,
        unknown_columns,
    } = write_table(sweep)?;
    note(&format!(
        "sweep: {ok} ok, {failed} failed or not done; table {}",
        path.display()
    ));
    if !unknown_columns.is_empty() {
        note(&format!(
            "columns in no summary (empty cells): {}",
            unknown_columns.join(", ")
        ));
        return Ok(ExitCode::from(1));
    }
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
