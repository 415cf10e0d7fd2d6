//! Writing files so that a failure never leaves a half-written one in place: everything is
//! written to a hidden temporary file beside the target (`.NAME.SUFFIX`), flushed to disk, and
//! renamed over the target only when complete.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// `DIR/.NAME.suffix` beside `path`.
pub fn hidden_sibling(path: &Path, suffix: &str) -> PathBuf {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.join(format!(".{name}.{suffix}"))
}

/// Write `path` through `write` (given a buffered writer on the temporary file), atomically:
/// on any error the temporary file is removed and an existing `path` is left untouched.
pub fn write_atomically<E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> Result<(), E>,
) -> Result<(), E>
where
    E: From<std::io::Error>,
{
    let tmp = hidden_sibling(path, &format!("tmp{}", std::process::id()));
    let result = (|| -> Result<(), E> {
        let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
        write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        std::fs::rename(&tmp, path)?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
