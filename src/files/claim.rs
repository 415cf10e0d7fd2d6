//! Claiming a command's outputs before it does any work, so that what it writes at the end is
//! its own and complete:
//!
//! - **Every output is checked first** ([`super::write::resolve`]): a folder given as a file, a
//!   folder that does not exist, a symbolic link into one, a file given as a folder — each is an
//!   error naming the flag, before a culture is built or a step is run.
//! - **No two outputs are one file**, however they are spelled (`x.csv`, `./x.csv`, an absolute
//!   path, a path through a linked folder, a link to the other: canonical folder + name), and
//!   no output is one of the command's inputs (its scene, its culture file). Devices and FIFOs
//!   (`/dev/null`), written through rather than replaced, may be shared.
//! - **One writer per output**: each regular output (and output folder) is locked for as long
//!   as the command runs, with an advisory lock (`flock`) on a hidden file beside it,
//!   `.NAME.lock`, that holds the writer's process id. A second process that wants the same
//!   output is refused at once, naming the output and the process that holds it; it never
//!   writes another run's rows into it, nor has its own overwritten. The system releases the
//!   lock when its process ends, however it ends; the file is removed when the claim is
//!   dropped (a killed process leaves it behind, unlocked, and the next claim reuses it).
//!
//! Locks are advisory: they keep culturesim processes apart (on one machine, or on a network
//! file system whose `flock` is shared), not other programs.

use std::fs::{File, TryLockError};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use super::write::{Target, Unwritable, resolve};

/// Why a command's outputs cannot be claimed. All of them are bad input (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum ClaimError {
    #[error("{flag} {}: {why}", path.display())]
    Unwritable {
        flag: String,
        path: PathBuf,
        why: Unwritable,
    },
    #[error("{flag} {}: {why}", path.display())]
    NotAFolder {
        flag: String,
        path: PathBuf,
        why: String,
    },
    #[error("{a} and {b} are the same file ({}): give each its own", path.display())]
    Same { a: String, b: String, path: PathBuf },
    #[error(
        "{output} {} is {input}, which this command reads: writing it would replace it; give \
         another file",
        path.display()
    )]
    Input {
        output: String,
        input: String,
        path: PathBuf,
    },
    #[error(
        "{flag} {}: another culturesim process{} is writing it now; wait for it to end, or give \
         another file",
        path.display(),
        holder.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    Busy {
        flag: String,
        path: PathBuf,
        holder: Option<u32>,
    },
    #[error("{flag} {}: cannot create its lock file {}: {error}", path.display(), lock.display())]
    Lock {
        flag: String,
        path: PathBuf,
        lock: PathBuf,
        error: std::io::Error,
    },
}

/// What an output is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    File,
    /// A folder the command fills (`--plots`), created if missing.
    Folder,
}

/// The outputs (and inputs) of one command, to be checked and locked together by
/// [`Claims::acquire`].
#[derive(Debug, Default)]
pub struct Claims {
    outputs: Vec<(String, PathBuf, Kind)>,
    inputs: Vec<(String, PathBuf)>,
}

impl Claims {
    pub fn new() -> Claims {
        Claims::default()
    }

    /// An output file, if given, named in messages by `flag` (`--lvm`).
    pub fn file(mut self, flag: &str, path: Option<&Path>) -> Claims {
        if let Some(p) = path {
            self.outputs
                .push((flag.into(), p.to_path_buf(), Kind::File));
        }
        self
    }

    /// An output folder, if given (`--plots DIR`).
    pub fn folder(mut self, flag: &str, path: Option<&Path>) -> Claims {
        if let Some(p) = path {
            self.outputs
                .push((flag.into(), p.to_path_buf(), Kind::Folder));
        }
        self
    }

    /// A file the command reads (`the scene`, `--culture`), which no output may replace.
    pub fn input(mut self, what: &str, path: Option<&Path>) -> Claims {
        if let Some(p) = path {
            self.inputs.push((what.into(), p.to_path_buf()));
        }
        self
    }

    /// Check every output and lock each for this process (module doc); the locks are held
    /// until the returned [`Held`] is dropped.
    pub fn acquire(self) -> Result<Held, ClaimError> {
        let mut resolved: Vec<(String, PathBuf, Option<PathBuf>)> = Vec::new();
        for (flag, path, kind) in &self.outputs {
            let real = match kind {
                Kind::File => match resolve(path) {
                    Ok(Target::Regular(real)) => Some(real),
                    Ok(Target::Special(_)) => None,
                    Err(why) => {
                        return Err(ClaimError::Unwritable {
                            flag: flag.clone(),
                            path: path.clone(),
                            why,
                        });
                    }
                },
                Kind::Folder => {
                    Some(folder_identity(path).map_err(|why| ClaimError::NotAFolder {
                        flag: flag.clone(),
                        path: path.clone(),
                        why,
                    })?)
                }
            };
            if let Some(r) = &real
                && let Some((other, _, _)) = resolved
                    .iter()
                    .find(|(_, _, o)| o.as_deref() == Some(r.as_path()))
            {
                return Err(ClaimError::Same {
                    a: other.clone(),
                    b: flag.clone(),
                    path: path.clone(),
                });
            }
            resolved.push((flag.clone(), path.clone(), real));
        }
        for (what, path) in &self.inputs {
            let Ok(real) = std::fs::canonicalize(path) else {
                continue;
            };
            if let Some((flag, p, _)) = resolved
                .iter()
                .find(|(_, _, o)| o.as_deref() == Some(real.as_path()))
            {
                return Err(ClaimError::Input {
                    output: flag.clone(),
                    input: what.clone(),
                    path: p.clone(),
                });
            }
        }
        let mut held = Held { locks: Vec::new() };
        for ((flag, path, real), (_, _, kind)) in resolved.into_iter().zip(&self.outputs) {
            let Some(real) = real else { continue };
            if *kind == Kind::Folder
                && let Some(up) = real.parent()
            {
                // The folders above a new output folder, made now rather than at its first
                // file, so that its lock has a place beside it.
                std::fs::create_dir_all(up).map_err(|error| ClaimError::Lock {
                    flag: flag.clone(),
                    path: path.clone(),
                    lock: Lock::path_for(&real),
                    error,
                })?;
            }
            held.locks.push(Lock::take(&flag, &path, &real)?);
        }
        Ok(held)
    }
}

/// A folder output's canonical path: the folder itself if it exists, else its nearest existing
/// ancestor's canonical path with the rest appended (it is created when written).
fn folder_identity(path: &Path) -> Result<PathBuf, String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => return std::fs::canonicalize(path).map_err(|e| e.to_string()),
        Ok(_) => return Err("it is a file, not a folder".into()),
        Err(_) => {}
    }
    let mut rest = Vec::new();
    let mut at = path;
    loop {
        match at.file_name() {
            Some(name) => rest.push(name.to_os_string()),
            None => return Err("cannot be created here".into()),
        }
        at = at.parent().unwrap_or(Path::new(""));
        let probe = if at.as_os_str().is_empty() {
            Path::new(".")
        } else {
            at
        };
        match std::fs::metadata(probe) {
            Ok(m) if m.is_dir() => {
                let mut real = std::fs::canonicalize(probe).map_err(|e| e.to_string())?;
                real.extend(rest.iter().rev());
                return Ok(real);
            }
            Ok(_) => return Err(format!("{} is a file, not a folder", probe.display())),
            Err(_) if at.as_os_str().is_empty() => {
                return Err("cannot be created here".into());
            }
            Err(_) => {}
        }
    }
}

/// The outputs a command holds (see [`Claims::acquire`]); dropping it releases them.
#[derive(Debug)]
pub struct Held {
    locks: Vec<Lock>,
}

/// One output's lock: the locked file, and its path (removed on drop).
#[derive(Debug)]
pub struct Lock {
    file: File,
    path: PathBuf,
}

/// Outcome of one try for a lock.
enum Try {
    Held(Lock),
    Busy(Option<u32>),
}

impl Lock {
    /// The lock file of the output at `real` (canonical): `.NAME.lock` beside it.
    pub fn path_for(real: &Path) -> PathBuf {
        let name = real
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        real.parent()
            .unwrap_or(Path::new("."))
            .join(format!(".{name}.lock"))
    }

    /// Lock the output at `real` for this process, or say who holds it.
    fn take(flag: &str, path: &Path, real: &Path) -> Result<Lock, ClaimError> {
        let lock = Lock::path_for(real);
        match Lock::try_at(&lock) {
            Ok(Try::Held(l)) => Ok(l),
            Ok(Try::Busy(holder)) => Err(ClaimError::Busy {
                flag: flag.into(),
                path: path.to_path_buf(),
                holder,
            }),
            Err(error) => Err(ClaimError::Lock {
                flag: flag.into(),
                path: path.to_path_buf(),
                lock,
                error,
            }),
        }
    }

    /// Try to lock the file at `lock` (created if missing) without waiting: `None` when another
    /// process holds it.
    pub fn try_lock(lock: &Path) -> std::io::Result<Option<Lock>> {
        Ok(match Lock::try_at(lock)? {
            Try::Held(l) => Some(l),
            Try::Busy(_) => None,
        })
    }

    fn try_at(lock: &Path) -> std::io::Result<Try> {
        // A holder removes the file as it lets go: a lock won on a file no longer at the path
        // guards nothing, so try again on the file that is there now.
        for _ in 0..64 {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(lock)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    return Ok(Try::Busy(text.trim().parse().ok()));
                }
                Err(TryLockError::Error(e)) => return Err(e),
            }
            let here = file.metadata()?;
            let same = std::fs::metadata(lock)
                .is_ok_and(|now| now.ino() == here.ino() && now.dev() == here.dev());
            if same {
                file.set_len(0)?;
                file.rewind()?;
                write!(file, "{}", std::process::id())?;
                return Ok(Try::Held(Lock {
                    file,
                    path: lock.to_path_buf(),
                }));
            }
        }
        Err(std::io::Error::other(
            "the lock file kept being replaced while it was taken",
        ))
    }

    /// Whether another process holds the lock at `lock` now (a probe: taken and let go at once).
    pub fn is_held_elsewhere(lock: &Path) -> bool {
        matches!(Lock::try_at(lock), Ok(Try::Busy(_)))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Removed while still locked, then unlocked by closing: a process that opened the old
        // file in between finds it gone from the path and tries again (see `try_at`).
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_file_under_two_spellings_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = std::fs::canonicalize(dir.path()).unwrap();
        std::os::unix::fs::symlink(&d, d.join("here")).unwrap();
        let a = d.join("x.csv");
        let b = d.join("here/./x.csv");
        let e = Claims::new()
            .file("--spikes", Some(&a))
            .file("--summary", Some(&b))
            .acquire()
            .unwrap_err();
        assert!(matches!(e, ClaimError::Same { .. }), "{e}");
        assert!(e.to_string().contains("--spikes and --summary"), "{e}");
        // Devices may be shared.
        let dev = Path::new("/dev/null");
        Claims::new()
            .file("--spikes", Some(dev))
            .file("--summary", Some(dev))
            .acquire()
            .unwrap();
    }

    #[test]
    fn an_input_is_never_an_output() {
        let dir = tempfile::tempdir().unwrap();
        let scene = dir.path().join("s.toml");
        std::fs::write(&scene, "").unwrap();
        let e = Claims::new()
            .file("--summary", Some(&scene))
            .input("the scene", Some(&scene))
            .acquire()
            .unwrap_err();
        assert!(matches!(e, ClaimError::Input { .. }), "{e}");
    }

    #[test]
    fn a_held_output_is_busy_until_released() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run.lvm");
        let held = Claims::new().file("--lvm", Some(&out)).acquire().unwrap();
        let lock = Lock::path_for(&std::fs::canonicalize(dir.path()).unwrap().join("run.lvm"));
        assert!(lock.exists());
        // flock locks belong to open files: a second open in this process conflicts as a second
        // process would.
        let e = Claims::new()
            .file("--lvm", Some(&out))
            .acquire()
            .unwrap_err();
        assert!(
            matches!(e, ClaimError::Busy { holder: Some(p), .. } if p == std::process::id()),
            "{e}"
        );
        drop(held);
        assert!(!lock.exists());
        Claims::new().file("--lvm", Some(&out)).acquire().unwrap();
    }

    #[test]
    fn folders_are_checked_as_folders() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("f");
        std::fs::write(&f, "").unwrap();
        let e = Claims::new()
            .folder("--plots", Some(&f))
            .acquire()
            .unwrap_err();
        assert!(e.to_string().contains("is a file, not a folder"), "{e}");
        Claims::new()
            .folder("--plots", Some(&dir.path().join("new/deeper")))
            .acquire()
            .unwrap();
        let e = Claims::new()
            .folder("--plots", Some(&f.join("sub")))
            .acquire()
            .unwrap_err();
        assert!(e.to_string().contains("not a folder"), "{e}");
    }
}
