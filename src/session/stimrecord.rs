//! The stimulation record of an LVM recording: what was stimulated when, kept beside the LVM file
//! so that `replay` blanks and subtracts the artefacts of what really happened, not of a
//! schedule it assumes. An LVM file has no place for it that LabVIEW readers keep (its Comment
//! column holds one comment per segment), so it is a companion file named after the recording:
//! `NAME.lvm` → `NAME.stimulation.csv`, one row per change of one electrode's stimulus:
//!
//! ```text
//! step,electrode,amplitude_mv
//! 5000,12,30
//! 5001,12,0
//! ```
//!
//! From dish state `step` (0-based, 1 ms each) on, `electrode` (by its name in the LVM's column
//! line) receives `amplitude_mv` each step, until its next row; before its first row, 0. Rows
//! are in step order. Written while the run streams (bounded memory), to a hidden temporary
//! file renamed into place when the run ends, like the LVM.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::SessionError;

/// The stimulation record that belongs with the LVM file `lvm`.
pub fn path_for(lvm: &Path) -> PathBuf {
    lvm.with_extension("stimulation.csv")
}

/// Writes a stimulation record as a run streams.
pub struct StimWriter {
    path: PathBuf,
    tmp: PathBuf,
    /// Before `staged`: a writer dropped unfinished closes its file before the temporary is
    /// removed.
    out: BufWriter<std::fs::File>,
    staged: crate::files::Staged,
    names: Vec<String>,
    last: Vec<f32>,
}

impl StimWriter {
    /// The record for the LVM file `lvm`, whose electrodes are `names`.
    pub fn create(lvm: &Path, names: &[String]) -> Result<StimWriter, SessionError> {
        let path = path_for(lvm);
        let io = |source| SessionError::Io {
            what: "cannot create",
            path: path.clone(),
            source,
        };
        let mut staged = crate::files::Staged::default();
        let (f, tmp) = staged.create(&path).map_err(io)?;
        let mut out = BufWriter::new(f);
        writeln!(out, "step,electrode,amplitude_mv").map_err(io)?;
        Ok(StimWriter {
            path,
            tmp,
            out,
            staged,
            names: names.to_vec(),
            last: vec![0.0; names.len()],
        })
    }

    /// Step `t`'s stimulus per electrode.
    pub fn push(&mut self, t: u64, amps: &[f32]) -> Result<(), SessionError> {
        for (p, (&a, last)) in amps.iter().zip(self.last.iter_mut()).enumerate() {
            if a.to_bits() != last.to_bits() {
                // `{}` of an f32 prints the shortest text that reads back as the same value.
                writeln!(self.out, "{t},{},{a}", self.names[p]).map_err(|source| {
                    SessionError::Io {
                        what: "cannot write",
                        path: self.tmp.clone(),
                        source,
                    }
                })?;
                *last = a;
            }
        }
        Ok(())
    }

    /// Flush and put the record into place.
    pub fn finish(mut self) -> Result<(), SessionError> {
        let io = |what, source| SessionError::Io {
            what,
            path: self.path.clone(),
            source,
        };
        self.out.flush().map_err(|e| io("cannot write", e))?;
        drop(self.out);
        self.staged
            .commit()
            .map_err(|e| io("cannot put into place", e))
    }
}

/// A stimulation record read back: per electrode of an array, its changes in step order.
pub struct StimRecord {
    /// (step, electrode index, amplitude), in step order.
    changes: Vec<(u64, usize, f32)>,
    next: usize,
    amps: Vec<f32>,
    pads: Vec<usize>,
}

/// Why a stimulation record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StimRecordError {
    #[error("{}: {error}", path.display())]
    Csv { path: PathBuf, error: csv::Error },
    #[error("{}: the first line must be `step,electrode,amplitude_mv`", path.display())]
    Header { path: PathBuf },
    #[error("{}:{line}: {message}", path.display())]
    Row {
        path: PathBuf,
        line: u64,
        message: String,
    },
}

impl StimRecord {
    /// Read the record at `path` for electrodes `names` (the replay's array).
    pub fn read(path: &Path, names: &[String]) -> Result<StimRecord, StimRecordError> {
        let mut r = csv::Reader::from_path(path).map_err(|error| StimRecordError::Csv {
            path: path.to_path_buf(),
            error,
        })?;
        let header = r.headers().map_err(|error| StimRecordError::Csv {
            path: path.to_path_buf(),
            error,
        })?;
        if header.iter().collect::<Vec<_>>() != ["step", "electrode", "amplitude_mv"] {
            return Err(StimRecordError::Header {
                path: path.to_path_buf(),
            });
        }
        let mut changes = Vec::new();
        for rec in r.records() {
            let rec = rec.map_err(|error| StimRecordError::Csv {
                path: path.to_path_buf(),
                error,
            })?;
            let line = rec.position().map_or(0, |p| p.line());
            let bad = |message: String| StimRecordError::Row {
                path: path.to_path_buf(),
                line,
                message,
            };
            let step: u64 = rec[0]
                .parse()
                .map_err(|_| bad(format!("step `{}` is not a whole number", &rec[0])))?;
            let pad = names
                .iter()
                .position(|n| n == &rec[1])
                .ok_or_else(|| bad(format!("`{}` is not an electrode of the array", &rec[1])))?;
            let amp: f32 = match rec[2].parse::<f64>() {
                Ok(a) if a.is_finite() && (a as f32).is_finite() => a as f32,
                Ok(a) if a.is_finite() => {
                    return Err(bad(format!(
                        "amplitude `{}` mV is beyond what a stimulus holds (at most {:e} in size, \
                         a 32-bit float)",
                        &rec[2],
                        f32::MAX
                    )));
                }
                _ => {
                    return Err(bad(format!(
                        "amplitude `{}` is not a finite number",
                        &rec[2]
                    )));
                }
            };
            if changes.last().is_some_and(|&(s, _, _)| s > step) {
                return Err(bad(format!("step {step} comes after a later step")));
            }
            changes.push((step, pad, amp));
        }
        Ok(StimRecord {
            changes,
            next: 0,
            amps: vec![0.0; names.len()],
            pads: Vec::new(),
        })
    }

    /// The stimulus per electrode at step `t` (called with t = 0, 1, 2, …), and the electrodes
    /// stimulated then (non-zero amplitude; recomputed only when a row changed them).
    pub fn at(&mut self, t: u64) -> (&[f32], &[usize]) {
        let mut changed = false;
        while let Some(&(s, p, a)) = self.changes.get(self.next) {
            if s > t {
                break;
            }
            self.amps[p] = a;
            self.next += 1;
            changed = true;
        }
        if changed {
            self.pads.clear();
            self.pads
                .extend((0..self.amps.len()).filter(|&p| self.amps[p] != 0.0));
        }
        (&self.amps, &self.pads)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_record_reads_back_step_for_step() {
        let dir = tempfile::tempdir().unwrap();
        let lvm = dir.path().join("run.lvm");
        let names: Vec<String> = ["12", "13", "15"].map(String::from).to_vec();
        let steps: Vec<Vec<f32>> = (0..50u64)
            .map(|t| {
                let on = (10..13).contains(&t) || t == 40;
                vec![
                    if on { 30.0 } else { 0.0 },
                    if t >= 20 { 0.1 } else { 0.0 },
                    0.0,
                ]
            })
            .collect();
        let mut w = StimWriter::create(&lvm, &names).unwrap();
        for (t, a) in steps.iter().enumerate() {
            w.push(t as u64, a).unwrap();
        }
        w.finish().unwrap();
        let path = path_for(&lvm);
        assert_eq!(path.file_name().unwrap(), "run.stimulation.csv");
        let mut r = StimRecord::read(&path, &names).unwrap();
        for (t, a) in steps.iter().enumerate() {
            assert_eq!(r.at(t as u64).0, a.as_slice(), "step {t}");
        }
    }

    #[test]
    fn bad_rows_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.stimulation.csv");
        let names: Vec<String> = vec!["12".into()];
        for (text, want) in [
            (
                "step,electrode,amplitude_mv\n5,12,1\n3,12,0\n",
                ":3: step 3 comes after",
            ),
            (
                "step,electrode,amplitude_mv\n5,99,1\n",
                ":2: `99` is not an electrode",
            ),
            (
                "step,electrode,amplitude_mv\n5,12,NaN\n",
                ":2: amplitude `NaN`",
            ),
            ("time,pad\n", "the first line must be"),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = StimRecord::read(&path, &names).err().unwrap().to_string();
            assert!(e.contains(want), "{e}");
        }
    }
}
