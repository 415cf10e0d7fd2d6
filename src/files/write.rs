//! Writing files so that a failure never leaves a half-written one in place: everything is
//! written to a hidden temporary file beside the target, flushed to disk, and renamed over the
//! target only when complete.
//!
//! Only regular files are replaced that way. A symbolic link is followed (a chain of them, to
//! the end), and the file it points to is the one replaced (the link stays a link), whether or
//! not that file exists yet; a target that is not a regular file — a device node such as
//! `/dev/null`, a FIFO, a terminal — is written through in place, since renaming over it would
//! replace the device itself with a regular file (as root, the system's).
//! [`Staged`] defers the renames of several outputs of one command until all of them are made.
//!
//! **Temporary names are this process's own**: `.tmp<PID>.<N>.<NAME>`, created exclusively
//! (`O_EXCL`), so two processes writing the same output never write into one temporary file,
//! and whoever finds a dead process's leftovers ([`remove_temporaries`]: the sweep runner,
//! after a point it had to kill) can tell them from a live one's. A spool that is only read
//! back ([`spool`]) has no name at all: the system removes it when its process ends, however
//! it ends. Which process may write an output at all is [`super::claim`]'s business.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// What an output path is on disk, after following symbolic links.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// A regular file or nothing yet: written atomically at this (link-resolved, canonical)
    /// path.
    Regular(PathBuf),
    /// Something else (device node, FIFO, socket): written through in place.
    Special(PathBuf),
}

impl Target {
    /// The path writing really goes to.
    pub fn path(&self) -> &Path {
        match self {
            Target::Regular(p) | Target::Special(p) => p,
        }
    }
}

/// Why an output path cannot be written (found before anything runs, see [`resolve`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Unwritable {
    #[error("it is a folder; give a file name inside it")]
    Folder,
    #[error("the folder {} does not exist", .0.display())]
    NoFolder(PathBuf),
    #[error("{} is not a folder", .0.display())]
    NotAFolder(PathBuf),
    #[error("it is a symbolic link to {}, in a folder that does not exist", .0.display())]
    DanglingLink(PathBuf),
    #[error("{0}")]
    Links(String),
}

/// Where writing `path` goes: every symbolic link followed to its end, the result canonical
/// (so that two spellings of one file — `./x`, `x`, an absolute path, a path through a linked
/// folder — resolve to the same path). A file that does not exist yet resolves to its folder's
/// canonical path and its name; that folder must exist.
pub fn resolve(path: &Path) -> Result<Target, Unwritable> {
    let end = follow_links(path)?;
    if let Ok(meta) = std::fs::metadata(&end) {
        if meta.is_dir() {
            return Err(Unwritable::Folder);
        }
        let real = std::fs::canonicalize(&end).unwrap_or(end);
        return Ok(match meta.is_file() {
            true => Target::Regular(real),
            false => Target::Special(real),
        });
    }
    let Some(name) = end.file_name() else {
        // `..`, `/`, or a path ending in a separator.
        return Err(Unwritable::Folder);
    };
    let dir = parent(&end);
    let linked = end.as_path() != path;
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {
            let dir = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
            Ok(Target::Regular(dir.join(name)))
        }
        Ok(_) => Err(Unwritable::NotAFolder(dir.to_path_buf())),
        Err(_) if linked => Err(Unwritable::DanglingLink(end.clone())),
        Err(_) => Err(Unwritable::NoFolder(dir.to_path_buf())),
    }
}

/// Where writing `path` really goes ([`resolve`]; a path it refuses is written as given, and
/// fails there with the system's error).
pub fn target(path: &Path) -> Target {
    resolve(path).unwrap_or_else(|_| Target::Regular(path.to_path_buf()))
}

/// The folder of `path` (`.` for a bare name).
fn parent(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// `path` with every symbolic link followed, the last one's target need not exist.
fn follow_links(path: &Path) -> Result<PathBuf, Unwritable> {
    let mut p = path.to_path_buf();
    // Linux's own limit (MAXSYMLINKS).
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let next = std::fs::read_link(&p)
                    .map_err(|e| Unwritable::Links(format!("cannot read the link: {e}")))?;
                p = match next.is_absolute() {
                    true => next,
                    false => parent(&p).join(next),
                };
            }
            _ => return Ok(p),
        }
    }
    Err(Unwritable::Links(
        "more than 40 symbolic links in a row (a loop?)".into(),
    ))
}

/// Temporaries of this process, numbered so that none is reused.
static NEXT_TEMPORARY: AtomicUsize = AtomicUsize::new(0);

/// The prefix of every temporary file process `pid` creates.
pub fn temporary_prefix(pid: u32) -> String {
    format!(".tmp{pid}.")
}

/// A new temporary name for `target`: beside a regular file, in the system's temporary folder
/// for a special one (never beside a device node in `/dev`).
fn temporary_for(target: &Target) -> PathBuf {
    let (dir, name) = match target {
        Target::Regular(p) => (parent(p).to_path_buf(), p.file_name()),
        Target::Special(p) => (std::env::temp_dir(), p.file_name()),
    };
    let name = name
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = NEXT_TEMPORARY.fetch_add(1, Ordering::Relaxed);
    dir.join(format!(
        "{}{n}.{name}",
        temporary_prefix(std::process::id())
    ))
}

/// Remove what process `pid` (no longer running) left of its temporary files in `dir` and the
/// folders below it; the number removed.
pub fn remove_temporaries(dir: &Path, pid: u32) -> usize {
    let prefix = temporary_prefix(pid);
    let mut removed = 0;
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    for entry in entries.flatten() {
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            removed += remove_temporaries(&entry.path(), pid);
        } else if entry.file_name().to_string_lossy().starts_with(&prefix)
            && std::fs::remove_file(entry.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}

/// A scratch file for data written once and read back by this process (the LVM's spool), in
/// the folder of `beside` (so it takes space where the output will): it has no name, and the
/// system frees it when it is closed or the process ends, however it ends.
pub fn spool(beside: &Path) -> std::io::Result<std::fs::File> {
    match target(beside) {
        Target::Regular(p) => tempfile::tempfile_in(parent(&p)),
        Target::Special(_) => tempfile::tempfile(),
    }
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
    /// Create the temporary file for the output `path` (exclusively: see the module doc) and
    /// return it with its path, to be filled by the caller (by any writer: the name keeps
    /// `path`'s, extension included, behind a hidden prefix) and put into place at commit.
    pub fn create(&mut self, path: &Path) -> std::io::Result<(std::fs::File, PathBuf)> {
        let target = target(path);
        let tmp = temporary_for(&target);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        self.pending.push((tmp.clone(), target));
        Ok((file, tmp))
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
        let (file, tmp) = self.create(path)?;
        let result = (|| -> Result<(), E> {
            let mut w = BufWriter::with_capacity(1 << 20, file);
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

    /// Put every staged output into place; an error names the output it failed on. Special
    /// targets are written through first (a device can fail as it is written: `/dev/full`),
    /// then the regular ones renamed, so that a failure leaves every regular target as it was.
    pub fn commit(mut self) -> std::io::Result<()> {
        let mut pending = std::mem::take(&mut self.pending);
        pending.sort_by_key(|(_, t)| matches!(t, Target::Regular(_)));
        let mut iter = pending.into_iter();
        while let Some((tmp, target)) = iter.next() {
            let done = match &target {
                Target::Regular(real) => std::fs::rename(&tmp, real),
                Target::Special(real) => write_through(&tmp, real),
            };
            if let Err(e) = done {
                let _ = std::fs::remove_file(&tmp);
                self.pending = iter.collect();
                let what = match target {
                    Target::Regular(_) => "cannot put into place",
                    Target::Special(_) => "cannot write",
                };
                return Err(std::io::Error::new(
                    e.kind(),
                    format!("{what} {}: {e}", target.path().display()),
                ));
            }
        }
        Ok(())
    }
}

/// Copy `tmp` into the special file `real` (opened for writing, not replaced) and remove `tmp`.
fn write_through(tmp: &Path, real: &Path) -> std::io::Result<()> {
    let result = (|| {
        let mut from = std::fs::File::open(tmp)?;
        let mut to = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(real)?;
        std::io::copy(&mut from, &mut to)?;
        // No sync: a FIFO or a terminal has nothing to sync (fsync fails on them).
        to.flush()
    })();
    let _ = std::fs::remove_file(tmp);
    result
}

impl Drop for Staged {
    fn drop(&mut self) {
        for (tmp, _) in &self.pending {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_of_one_file_resolve_alike() {
        let dir = tempfile::tempdir().unwrap();
        let d = std::fs::canonicalize(dir.path()).unwrap();
        std::fs::create_dir(d.join("real")).unwrap();
        std::os::unix::fs::symlink(d.join("real"), d.join("linked")).unwrap();
        let want = Target::Regular(d.join("real/x.csv"));
        assert_eq!(resolve(&d.join("real/x.csv")).unwrap(), want);
        assert_eq!(resolve(&d.join("real/./x.csv")).unwrap(), want);
        assert_eq!(resolve(&d.join("linked/x.csv")).unwrap(), want);
        assert_eq!(resolve(&d.join("linked/../real/x.csv")).unwrap(), want);
        // A link to a file that does not exist yet is the file it names.
        std::os::unix::fs::symlink(d.join("real/x.csv"), d.join("l.csv")).unwrap();
        assert_eq!(resolve(&d.join("l.csv")).unwrap(), want);
    }

    #[test]
    fn unwritable_paths_say_why() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        assert_eq!(resolve(d), Err(Unwritable::Folder));
        assert!(matches!(
            resolve(&d.join("no/x.csv")),
            Err(Unwritable::NoFolder(_))
        ));
        std::os::unix::fs::symlink(d.join("no/y.json"), d.join("dangling")).unwrap();
        assert!(matches!(
            resolve(&d.join("dangling")),
            Err(Unwritable::DanglingLink(_))
        ));
        std::fs::write(d.join("file"), "").unwrap();
        assert!(matches!(
            resolve(&d.join("file/x.csv")),
            Err(Unwritable::NotAFolder(_))
        ));
        std::os::unix::fs::symlink(d.join("loop"), d.join("loop")).unwrap();
        assert!(matches!(
            resolve(&d.join("loop")),
            Err(Unwritable::Links(_))
        ));
        assert!(matches!(
            resolve(Path::new("/dev/null")),
            Ok(Target::Special(_))
        ));
    }

    #[test]
    fn temporaries_are_this_process_s_and_removable_by_pid() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.txt");
        let mut s = Staged::default();
        let (_, t1) = s.create(&out).unwrap();
        let (_, t2) = s.create(&out).unwrap();
        assert_ne!(t1, t2);
        let name = t1.file_name().unwrap().to_string_lossy().into_owned();
        assert!(name.starts_with(&temporary_prefix(std::process::id())));
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        std::fs::write(dir.path().join("sub/.tmp4194305.0.x"), "").unwrap();
        std::fs::write(dir.path().join("sub/keep"), "").unwrap();
        assert_eq!(remove_temporaries(dir.path(), 4_194_305), 1);
        assert!(dir.path().join("sub/keep").exists());
        drop(s);
        assert!(!t1.exists() && !t2.exists());
    }
}
