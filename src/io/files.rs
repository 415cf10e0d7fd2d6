//! Writing files so that a failure never leaves a half-written one in place: everything is
//! written to a hidden temporary file beside the target (`.NAME.SUFFIX`), flushed to disk, and
//! renamed over the target only when complete.
//!
//! Only regular files are replaced that way. A symbolic link is followed, and the file it points
//! to is the one replaced (the link stays a link); a target that is not a regular file — a device
//! node such as `/dev/null`, a FIFO, a terminal — is written through in place, since renaming
//! over it would replace the device itself with a regular file (as root, the system's).
//! [`Staged`] defers the renames of several outputs of one command until all of them are made.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// What an output path is on disk, after following symbolic links.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// A regular file or nothing yet: written atomically at this (link-resolved) path.
    Regular(PathBuf),
    /// Something else (device node, FIFO, socket): written through in place.
    Special(PathBuf),
}

/// Where writing `path` really goes.
pub fn target(path: &Path) -> Target {
    let meta = std::fs::symlink_metadata(path);
    let resolved = match &meta {
        Ok(m) if m.file_type().is_symlink() => match std::fs::canonicalize(path) {
            Ok(real) => real,
            // A dangling link: creating through it makes the file it names.
            Err(_) => return Target::Special(path.to_path_buf()),
        },
        _ => path.to_path_buf(),
    };
    match std::fs::metadata(&resolved) {
        Ok(m) if !m.is_file() && !m.is_dir() => Target::Special(resolved),
        _ => Target::Regular(resolved),
    }
}

/// `DIR/.NAME.suffix` beside `path` (beside the file a link points to). For a target that is
/// not a regular file it lies in the system's temporary folder instead, so that nothing is ever
/// created next to a device node (in `/dev`).
pub fn hidden_sibling(path: &Path, suffix: &str) -> PathBuf {
    let (real, special) = match target(path) {
        Target::Regular(p) => (p, false),
        Target::Special(p) => (p, true),
    };
    let name = real
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if special {
        return std::env::temp_dir().join(format!(".{name}.{suffix}.{}", std::process::id()));
    }
    let dir = real
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    dir.join(format!(".{name}.{suffix}"))
}

/// Write `path` through `write` (given a buffered writer on the temporary file), atomically:
/// on any error the temporary file is removed and an existing `path` is left untouched. A
/// special file is written through instead (see the module doc).
pub fn write_atomically<E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> Result<(), E>,
) -> Result<(), E>
where
    E: From<std::io::Error>,
{
    let mut staged = Staged::default();
    staged.write(path, write)?;
    staged.commit()?;
    Ok(())
}

/// Outputs written to temporary files, put into place together by [`Staged::commit`]; on drop
/// without a commit the temporaries are removed and every existing target is left as it was. A
/// command with several outputs (a culture file and its map) stages them all, so a failure in
/// the last leaves none replaced. At commit a regular target is renamed over; a special one is
/// written through from its temporary (a FIFO or a device gets its bytes only once all are made).
#[derive(Debug, Default)]
pub struct Staged {
    /// (temporary, target) pairs waiting for commit.
    pending: Vec<(PathBuf, Target)>,
}

impl Staged {
    /// A temporary path for the output `path`, to be filled by the caller (by any writer: it
    /// keeps `path`'s name, extension included, behind a hidden prefix) and put into place at
    /// commit.
    pub fn reserve(&mut self, path: &Path) -> PathBuf {
        let target = target(path);
        let (dir, name) = match &target {
            Target::Regular(p) => (
                p.parent()
                    .filter(|d| !d.as_os_str().is_empty())
                    .unwrap_or(Path::new("."))
                    .to_path_buf(),
                p.file_name(),
            ),
            // Never beside a device node: in the system's temporary folder.
            Target::Special(p) => (std::env::temp_dir(), p.file_name()),
        };
        let name = name
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = dir.join(format!(
            ".tmp{}.{}.{name}",
            std::process::id(),
            self.pending.len()
        ));
        self.pending.push((tmp.clone(), target));
        tmp
    }

    /// Write one output through `write` (given a buffered writer on its temporary file).
    pub fn write<E>(
        &mut self,
        path: &Path,
        write: impl FnOnce(&mut BufWriter<std::fs::File>) -> Result<(), E>,
    ) -> Result<(), E>
    where
        E: From<std::io::Error>,
    {
        let tmp = self.reserve(path);
        let result = (|| -> Result<(), E> {
            let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
            write(&mut w)?;
            w.flush()?;
            w.get_ref().sync_all()?;
            Ok(())
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
            self.pending.pop();
        }
        result
    }

    /// Put every staged output into place.
    pub fn commit(mut self) -> std::io::Result<()> {
        let pending = std::mem::take(&mut self.pending);
        let mut iter = pending.into_iter();
        while let Some((tmp, target)) = iter.next() {
            let done = match &target {
                Target::Regular(real) => std::fs::rename(&tmp, real),
                Target::Special(real) => write_through(&tmp, real),
            };
            if let Err(e) = done {
                let _ = std::fs::remove_file(&tmp);
                self.pending = iter.collect();
                return Err(e);
            }
        }
        Ok(())
    }
}

/// Copy `tmp` into the special file `real` (opened for writing, not replaced) and remove `tmp`.
fn write_through(tmp: &Path, real: &Path) -> std::io::Result<()> {
    let mut from = std::fs::File::open(tmp)?;
    let mut to = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(real)?;
    std::io::copy(&mut from, &mut to)?;
    // No sync: a FIFO or a terminal has nothing to sync (fsync fails on them).
    to.flush()?;
    std::fs::remove_file(tmp)
}

impl Drop for Staged {
    fn drop(&mut self) {
        for (tmp, _) in &self.pending {
            let _ = std::fs::remove_file(tmp);
        }
    }
}
