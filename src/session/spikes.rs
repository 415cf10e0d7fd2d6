//! The spike train of every neuron (`run --spikes`, `loop --spikes`): one CSV row per spike, in
//! the order the engine produced them (time, then neuron):
//!
//! ```text
//! t_ms,neuron
//! 3,1207
//! 3,2210
//! 4,17
//! ```
//!
//! `t_ms` is stamped as `culturesim neuron` stamps it: a spike produced by step n (0-based) is at
//! n + 1 ms, so the first possible row is at 1 ms; `neuron` is the 0-based index of the cell in
//! the culture (the row of `info --cells`). Written as the run streams (bounded memory), to a
//! hidden temporary file put into place when the session ends — at its length, on Ctrl-C or on
//! an error — so the file is always valid and complete up to the last step that reached the
//! outputs; a device or FIFO (`--spikes /dev/null`) is written through at the end and never
//! replaced (see [`crate::files::Staged`]). A batch whose spikes did not all fit the engine's
//! raster is an error ([`SessionError::SpikesDropped`]): the file is never silently incomplete.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::SessionError;
use crate::files::Staged;

/// The header line of a spike file.
pub const SPIKES_HEADER: &str = "t_ms,neuron";

/// Writes a spike file as a session streams.
pub struct SpikeWriter {
    path: PathBuf,
    tmp: PathBuf,
    /// Before `staged`: a writer dropped unfinished closes its file before the temporary is
    /// removed.
    out: BufWriter<std::fs::File>,
    staged: Staged,
    rows: u64,
}

impl SpikeWriter {
    /// Start the spike file `path` (its header written to a temporary file beside it). A
    /// folder, or a folder that does not exist, is an error now rather than at the end.
    pub fn create(path: &Path) -> Result<SpikeWriter, SessionError> {
        if path.is_dir() {
            return Err(SessionError::Io {
                what: "cannot write the spike file",
                path: path.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    "it is a folder; give a file name such as spikes.csv",
                ),
            });
        }
        let mut staged = Staged::default();
        let io = |source| SessionError::Io {
            what: "cannot create the spike file",
            path: path.to_path_buf(),
            source,
        };
        let (f, tmp) = staged.create(path).map_err(io)?;
        let mut out = BufWriter::with_capacity(1 << 20, f);
        writeln!(out, "{SPIKES_HEADER}").map_err(io)?;
        Ok(SpikeWriter {
            path: path.to_path_buf(),
            tmp,
            out,
            staged,
            rows: 0,
        })
    }

    /// The spikes of step `t` (0-based): each neuron that spiked, in order.
    pub fn push(&mut self, t: u64, neurons: impl Iterator<Item = u32>) -> Result<(), SessionError> {
        let t_ms = t + 1;
        for i in neurons {
            writeln!(self.out, "{t_ms},{i}").map_err(|source| SessionError::Io {
                what: "cannot write",
                path: self.tmp.clone(),
                source,
            })?;
            self.rows += 1;
        }
        Ok(())
    }

    /// Rows written so far (spikes).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flush and put the file into place.
    pub fn finish(mut self) -> Result<(), SessionError> {
        let io = |what, source| SessionError::Io {
            what,
            path: self.path.clone(),
            source,
        };
        self.out.flush().map_err(|e| io("cannot write", e))?;
        // fsync fails on nothing regular; a failure here is a real one.
        self.out
            .get_ref()
            .sync_all()
            .map_err(|e| io("cannot write", e))?;
        drop(self.out);
        self.staged
            .commit()
            .map_err(|e| io("cannot put into place", e))
    }
}

/// The spikes of batch step `s` in a batch's sorted `(batch step, neuron)` list: the range
/// `lo..hi` starting at `lo`, where the previous step's range ended.
pub(crate) fn step_range(spikes: &[(u32, u32)], lo: usize, s: u32) -> std::ops::Range<usize> {
    let mut lo = lo;
    while lo < spikes.len() && spikes[lo].0 < s {
        lo += 1;
    }
    let mut hi = lo;
    while hi < spikes.len() && spikes[hi].0 == s {
        hi += 1;
    }
    lo..hi
}

/// Raster entries to hold every spike of a batch (each neuron spikes at most once per step),
/// capped at 2²⁴ (128 MiB of raster, the GPU's default storage-buffer limit).
pub fn raster_capacity_for_spikes(neurons: usize, batch_steps: usize) -> u32 {
    (neurons as u64 * batch_steps as u64).clamp(65_536, 1 << 24) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_stamped_one_ms_after_their_step() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.csv");
        let mut w = SpikeWriter::create(&path).unwrap();
        let batch = [(0u32, 4u32), (0, 9), (2, 1)];
        let mut lo = 0;
        for s in 0..3u32 {
            let r = step_range(&batch, lo, s);
            w.push(100 + s as u64, batch[r.clone()].iter().map(|&(_, i)| i))
                .unwrap();
            lo = r.end;
        }
        assert_eq!(w.rows(), 3);
        // Nothing in place until the end.
        assert!(!path.exists());
        w.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, "t_ms,neuron\n101,4\n101,9\n103,1\n");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "no temporary left");
    }

    #[test]
    fn a_folder_is_refused_at_once() {
        let dir = tempfile::tempdir().unwrap();
        let e = SpikeWriter::create(dir.path()).err().unwrap().to_string();
        assert!(e.contains("it is a folder"), "{e}");
        let e = SpikeWriter::create(&dir.path().join("no/such/s.csv"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("cannot create the spike file"), "{e}");
    }

    #[test]
    fn the_raster_holds_every_spike_up_to_its_cap() {
        assert_eq!(raster_capacity_for_spikes(3000, 100), 300_000);
        assert_eq!(raster_capacity_for_spikes(10, 10), 65_536);
        assert_eq!(raster_capacity_for_spikes(1_000_000, 100), 1 << 24);
    }
}
