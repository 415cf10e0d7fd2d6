//! Reading input files within stated bounds, so that no input — `/dev/zero`, `/dev/urandom`, a
//! file that grows while it is read, a folder — makes a command read forever or fill memory.
//!
//! | input | what it may be | at most |
//! |---|---|---|
//! | scene file, sweep file | a regular file or a pipe (`<(…)`) | [`MAX_TEXT_BYTES`] (16 MiB) |
//! | culture file | a regular file (its size is known before it is read) | `culture::file::MAX_CULTURE_BYTES` (32 GiB), and no more than this machine's memory |
//! | electrode array file | a regular file or a pipe | [`MAX_TEXT_BYTES`] |
//!
//! A folder, a character or block device (`/dev/zero`) or a socket is refused by name of what
//! it is; a file over its bound is refused with the bound. Images and LVM recordings are read
//! by their own bounded readers ([`open`] refuses the same special files for them).

use std::io::Read;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};

/// Most bytes read from a scene, sweep or array file: a scene with every key and long lists
/// is a few kB; 16 MiB is room for generated ones.
pub const MAX_TEXT_BYTES: u64 = 16 << 20;

/// Why an input could not be read.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("cannot read {what} {}: {error}", path.display())]
    Io {
        what: &'static str,
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{what} {} is {kind}, not a file", path.display())]
    Special {
        what: &'static str,
        path: PathBuf,
        kind: &'static str,
    },
    #[error(
        "{what} {} is larger than {}, the most culturesim reads from a {what}{}",
        path.display(), bytes_text(*limit), note
    )]
    TooLarge {
        what: &'static str,
        path: PathBuf,
        limit: u64,
        note: &'static str,
    },
}

impl InputError {
    /// The input's path.
    pub fn path(&self) -> &Path {
        match self {
            InputError::Io { path, .. }
            | InputError::Special { path, .. }
            | InputError::TooLarge { path, .. } => path,
        }
    }
}

/// `n` bytes as the bounds above are written.
fn bytes_text(n: u64) -> String {
    match n {
        n if n >= 1 << 30 && n % (1 << 30) == 0 => format!("{} GiB", n >> 30),
        n if n >= 1 << 30 => format!("{:.1} GiB", n as f64 / (1u64 << 30) as f64),
        n if n >= 1 << 20 && n % (1 << 20) == 0 => format!("{} MiB", n >> 20),
        n => format!("{n} bytes"),
    }
}

/// Whether regular files only are accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accept {
    /// Regular files only (their size is checked before reading).
    Regular,
    /// Regular files and pipes (a pipe is bounded while it is read).
    RegularOrPipe,
}

/// Open `path` (described in messages as `what`: "scene file") for reading, refusing what
/// `accept` does not take; also returns its size where it is a regular file.
pub fn open(
    path: &Path,
    what: &'static str,
    accept: Accept,
) -> Result<(std::fs::File, Option<u64>), InputError> {
    let io = |error| InputError::Io {
        what,
        path: path.to_path_buf(),
        error,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    let kind = meta.file_type();
    let special = |kind| InputError::Special {
        what,
        path: path.to_path_buf(),
        kind,
    };
    if kind.is_dir() {
        return Err(special("a folder"));
    }
    if kind.is_char_device() {
        return Err(special("a character device"));
    }
    if kind.is_block_device() {
        return Err(special("a block device"));
    }
    if kind.is_socket() {
        return Err(special("a socket"));
    }
    if kind.is_fifo() && accept == Accept::Regular {
        return Err(special("a pipe (FIFO)"));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    Ok((file, kind.is_file().then_some(meta.len())))
}

/// Read all of `path`, at most `limit` bytes (see the module doc); `note` is appended to the
/// message that refuses a larger file.
pub fn read_bytes(
    path: &Path,
    what: &'static str,
    accept: Accept,
    limit: u64,
    note: &'static str,
) -> Result<Vec<u8>, InputError> {
    let too_large = || InputError::TooLarge {
        what,
        path: path.to_path_buf(),
        limit,
        note,
    };
    let (file, size) = open(path, what, accept)?;
    if size.is_some_and(|s| s > limit) {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(size.unwrap_or(0).min(limit) as usize);
    // One byte past the bound tells a file at the bound from one over it (a pipe, or a file
    // that grew since its size was read).
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|error| InputError::Io {
            what,
            path: path.to_path_buf(),
            error,
        })?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    Ok(bytes)
}

/// Read a text input (scene, sweep, array file) of at most [`MAX_TEXT_BYTES`], as UTF-8.
pub fn read_text(path: &Path, what: &'static str) -> Result<String, InputError> {
    let bytes = read_bytes(
        path,
        what,
        Accept::RegularOrPipe,
        MAX_TEXT_BYTES,
        "; is it really a text file?",
    )?;
    String::from_utf8(bytes).map_err(|e| InputError::Io {
        what,
        path: path.to_path_buf(),
        error: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (byte {} is not part of a UTF-8 character)",
                e.utf8_error().valid_up_to()
            ),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endless_and_special_inputs_are_refused() {
        let e = read_text(Path::new("/dev/zero"), "scene file").unwrap_err();
        assert_eq!(
            e.to_string(),
            "scene file /dev/zero is a character device, not a file"
        );
        let e = read_bytes(
            Path::new("/dev/urandom"),
            "culture file",
            Accept::Regular,
            1,
            "",
        )
        .unwrap_err();
        assert!(e.to_string().contains("character device"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = read_text(dir.path(), "sweep file").unwrap_err();
        assert!(e.to_string().ends_with("is a folder, not a file"), "{e}");
    }

    #[test]
    fn a_file_over_its_bound_is_refused_with_the_bound() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.toml");
        std::fs::write(&p, vec![b'#'; 100]).unwrap();
        assert_eq!(
            read_bytes(&p, "scene file", Accept::Regular, 100, "")
                .unwrap()
                .len(),
            100
        );
        let e = read_bytes(&p, "scene file", Accept::Regular, 99, "").unwrap_err();
        assert!(e.to_string().contains("larger than 99 bytes"), "{e}");
    }
}
