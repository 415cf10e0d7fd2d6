//! The binary culture file written by `culturesim build -o FILE`.
//!
//! Layout (all integers and floats little-endian):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 8 | magic `CULTSIM\x1a` |
//! | 8 | 4 | format version (u32, currently 1) |
//! | 12 | 4 | flags (u32, 0) |
//! | 16 | 8 | payload length P (u64) |
//! | 24 | P | payload |
//! | 24 + P | 4 | CRC-32 (IEEE) of bytes 0 .. 24 + P |
//!
//! Payload, version 1: `seed` u64 · `dish_um` f32 · `site_um` f32 · `cells_plated` u64 ·
//! scene TOML (u32 length + UTF-8) · cell count N (u64) · `x_um` N×f32 · `y_um` N×f32 ·
//! `kind` N×u8 (0 excitatory, 1 inhibitory) · electrode count E (u32) · `radius_um` f32 ·
//! reference index i32 (−1 none) · E × (name: u8 length + ASCII, `x_um` f32, `y_um` f32,
//! `diameter_um` f32) · synapse count M (u64) · `row_ptr` (N+1)×u32 · `target` M×u32 ·
//! `weight` M×f32 · `delay_ms` M×u16.
//!
//! Writing goes to a temporary file beside the target and is renamed into place, so an existing
//! file is never left half-written. Reading checks magic, version, length and checksum before
//! parsing, bounds every length by the bytes present, then checks the CSR's consistency: a
//! truncated, corrupted or newer file is an error, never a panic. A checksum-valid file is then
//! checked field by field against what `build` writes ([`super::contents`]): sizes positive,
//! cells and pads on the dish, names unique and LVM-safe, no unknown flag bits.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::Vec2;

use super::{CellKind, Cells, Csr, Culture, Electrode, ElectrodeArray};

pub const MAGIC: [u8; 8] = *b"CULTSIM\x1a";
pub const VERSION: u32 = 1;
const HEADER_LEN: usize = 24;

/// Why a culture file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum CultureFileError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error(transparent)]
    Input(#[from] crate::files::input::InputError),
    #[error("{path}: not a culture file (no culturesim magic number at the start)")]
    NotACulture { path: PathBuf },
    #[error(
        "{path}: culture file format version {found} is newer than this culturesim reads \
         (up to {VERSION}); rebuild the culture or update culturesim"
    )]
    NewerVersion { path: PathBuf, found: u32 },
    #[error("{path}: truncated: {detail}")]
    Truncated { path: PathBuf, detail: String },
    #[error("{path}: corrupted: checksum {found:08x} does not match the stored {stored:08x}")]
    Checksum {
        path: PathBuf,
        stored: u32,
        found: u32,
    },
    #[error("{path}: electrode name `{name}` is longer than the 255 bytes a culture file holds")]
    NameTooLong { path: PathBuf, name: String },
    #[error("{path}: the scene is {bytes} bytes, more than the 4 GiB a culture file holds")]
    SceneTooLong { path: PathBuf, bytes: usize },
    #[error("{path}: flags {flags:#010x} has bits this culturesim does not know (it writes 0)")]
    UnknownFlags { path: PathBuf, flags: u32 },
    #[error(
        "{path}: impossible culture (checksum valid, contents not what `build` writes): {error}"
    )]
    Impossible {
        path: PathBuf,
        error: super::contents::Impossible,
    },
    #[error("{path}: malformed culture at byte {offset}: {detail}")]
    Malformed {
        path: PathBuf,
        offset: usize,
        detail: String,
    },
}

/// Does this file start with the culture magic number? (Used to tell culture files from scenes.)
/// Only a regular file is looked into: a pipe would lose the bytes read, and a device is no
/// culture file.
pub fn looks_like_culture(path: &Path) -> bool {
    use std::io::Read;
    let mut buf = [0u8; 8];
    std::fs::metadata(path).is_ok_and(|m| m.is_file())
        && std::fs::File::open(path)
            .and_then(|mut f| f.read_exact(&mut buf))
            .is_ok_and(|_| buf == MAGIC)
}

/// A writer that keeps a running CRC-32 of what passes through it.
struct Crc<W: Write> {
    inner: W,
    hasher: crc32fast::Hasher,
}

impl<W: Write> Write for Crc<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

fn payload_len(c: &Culture) -> u64 {
    let n = c.cells.len() as u64;
    let m = c.synapses.synapses() as u64;
    let electrodes: u64 = c
        .array
        .electrodes
        .iter()
        .map(|e| 1 + e.name.len() as u64 + 12)
        .sum();
    8 + 4
        + 4
        + 8
        + 4
        + c.scene_toml.len() as u64
        + 8
        + n * 9
        + 4
        + 4
        + 4
        + electrodes
        + 8
        + (n + 1) * 4
        + m * 10
}

fn write_payload<W: Write>(w: &mut W, c: &Culture) -> std::io::Result<()> {
    w.write_all(&c.seed.to_le_bytes())?;
    w.write_all(&c.dish_um.to_le_bytes())?;
    w.write_all(&c.site_um.to_le_bytes())?;
    w.write_all(&c.cells_plated.to_le_bytes())?;
    w.write_all(&(c.scene_toml.len() as u32).to_le_bytes())?;
    w.write_all(c.scene_toml.as_bytes())?;
    w.write_all(&(c.cells.len() as u64).to_le_bytes())?;
    // All x, then all y: the file keeps the structure-of-arrays layout of version 1.
    write_f32s(w, c.cells.pos_um.iter().map(|p| p.x))?;
    write_f32s(w, c.cells.pos_um.iter().map(|p| p.y))?;
    let kinds: Vec<u8> = c.cells.kind.iter().map(|&k| k as u8).collect();
    w.write_all(&kinds)?;
    w.write_all(&(c.array.electrodes.len() as u32).to_le_bytes())?;
    w.write_all(&c.array.radius_um.to_le_bytes())?;
    let reference = c.array.reference.map(|r| r as i32).unwrap_or(-1);
    w.write_all(&reference.to_le_bytes())?;
    for e in &c.array.electrodes {
        w.write_all(&[e.name.len() as u8])?;
        w.write_all(e.name.as_bytes())?;
        w.write_all(&e.pos_um.x.to_le_bytes())?;
        w.write_all(&e.pos_um.y.to_le_bytes())?;
        w.write_all(&e.diameter_um.to_le_bytes())?;
    }
    w.write_all(&(c.synapses.synapses() as u64).to_le_bytes())?;
    write_u32s(w, &c.synapses.row_ptr)?;
    write_u32s(w, &c.synapses.target)?;
    write_f32s(w, c.synapses.weight.iter().copied())?;
    let mut buf = Vec::with_capacity(c.synapses.delay_ms.len() * 2);
    for d in &c.synapses.delay_ms {
        buf.extend_from_slice(&d.to_le_bytes());
    }
    w.write_all(&buf)
}

/// Little-endian f32s, written in blocks of 64 Ki values (one allocation, few writes).
fn write_f32s<W: Write>(w: &mut W, v: impl IntoIterator<Item = f32>) -> std::io::Result<()> {
    const BLOCK: usize = 4 << 16;
    let mut bytes = Vec::with_capacity(BLOCK);
    for x in v {
        bytes.extend_from_slice(&x.to_le_bytes());
        if bytes.len() == BLOCK {
            w.write_all(&bytes)?;
            bytes.clear();
        }
    }
    w.write_all(&bytes)
}

fn write_u32s<W: Write>(w: &mut W, v: &[u32]) -> std::io::Result<()> {
    for chunk in v.chunks(1 << 16) {
        let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
        w.write_all(&bytes)?;
    }
    Ok(())
}

/// Write `culture` to `path` (atomically: a temporary file renamed into place).
pub fn save(culture: &Culture, path: &Path) -> Result<(), CultureFileError> {
    let mut staged = crate::files::Staged::default();
    save_staged(culture, path, &mut staged)?;
    staged.commit().map_err(|error| CultureFileError::Io {
        path: path.to_path_buf(),
        error,
    })
}

/// Write `culture` for `path` into `staged`: it is put into place with the command's other
/// outputs, at their commit.
pub fn save_staged(
    culture: &Culture,
    path: &Path,
    staged: &mut crate::files::Staged,
) -> Result<(), CultureFileError> {
    check_writable(culture, path)?;
    let io = |error| CultureFileError::Io {
        path: path.to_path_buf(),
        error,
    };
    staged
        .write(path, |out| write_file(out, culture))
        .map_err(io)
}

/// What a culture file cannot hold: an electrode name longer than 255 bytes, a scene longer
/// than 4 GiB.
fn check_writable(culture: &Culture, path: &Path) -> Result<(), CultureFileError> {
    if let Some(e) = culture
        .array
        .electrodes
        .iter()
        .find(|e| e.name.len() > u8::MAX as usize)
    {
        return Err(CultureFileError::NameTooLong {
            path: path.to_path_buf(),
            name: e.name.clone(),
        });
    }
    if culture.scene_toml.len() > u32::MAX as usize {
        return Err(CultureFileError::SceneTooLong {
            path: path.to_path_buf(),
            bytes: culture.scene_toml.len(),
        });
    }
    Ok(())
}

/// The culture file's bytes, in memory (what [`save`] writes; [`parse`] reads them back): for
/// callers that carry a culture elsewhere than a file (the Python package's pickling).
pub fn to_bytes(culture: &Culture) -> Result<Vec<u8>, CultureFileError> {
    let name = Path::new("(in memory)");
    check_writable(culture, name)?;
    let mut out = Vec::with_capacity(payload_len(culture) as usize + 32);
    write_file(&mut out, culture).map_err(|error| CultureFileError::Io {
        path: name.to_path_buf(),
        error,
    })?;
    Ok(out)
}

/// Magic, version, payload and checksum, to `out`.
fn write_file<W: Write>(out: &mut W, culture: &Culture) -> std::io::Result<()> {
    let mut w = Crc {
        inner: out,
        hasher: crc32fast::Hasher::new(),
    };
    w.write_all(&MAGIC)?;
    w.write_all(&VERSION.to_le_bytes())?;
    w.write_all(&0u32.to_le_bytes())?;
    w.write_all(&payload_len(culture).to_le_bytes())?;
    write_payload(&mut w, culture)?;
    let crc = w.hasher.clone().finalize();
    w.inner.write_all(&crc.to_le_bytes())
}

/// Most bytes of a culture file culturesim reads: 32 GiB, a culture of about 130 million
/// neurons with 22 synapses each (and never more than this machine's memory).
pub const MAX_CULTURE_BYTES: u64 = 32 << 30;

/// Read a culture file: a regular file (a device or a pipe is refused by name: its size is not
/// known before it is read), of at most [`MAX_CULTURE_BYTES`] and this machine's memory.
pub fn load(path: &Path) -> Result<Culture, CultureFileError> {
    use crate::files::input::{Accept, read_bytes};
    let memory = crate::scene::memory::machine_bytes() as u64;
    let (limit, note) = match memory < MAX_CULTURE_BYTES {
        true => (memory, " on this machine (its memory)"),
        false => (MAX_CULTURE_BYTES, ""),
    };
    let bytes = read_bytes(path, "culture file", Accept::Regular, limit, note)?;
    parse(&bytes, path)
}

/// Parse the bytes of a culture file (`path` is only used in messages).
pub fn parse(bytes: &[u8], path: &Path) -> Result<Culture, CultureFileError> {
    let p = || path.to_path_buf();
    if bytes.len() < 8 || bytes[..8] != MAGIC {
        return Err(CultureFileError::NotACulture { path: p() });
    }
    if bytes.len() < HEADER_LEN {
        return Err(CultureFileError::Truncated {
            path: p(),
            detail: format!(
                "{} bytes, shorter than the {HEADER_LEN}-byte header",
                bytes.len()
            ),
        });
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap_or_default());
    if version > VERSION {
        return Err(CultureFileError::NewerVersion {
            path: p(),
            found: version,
        });
    }
    if version == 0 {
        return Err(CultureFileError::Malformed {
            path: p(),
            offset: 8,
            detail: "format version 0 does not exist".into(),
        });
    }
    let flags = u32::from_le_bytes(bytes[12..16].try_into().unwrap_or_default());
    let payload = u64::from_le_bytes(bytes[16..24].try_into().unwrap_or_default());
    let expected = (HEADER_LEN as u64)
        .checked_add(payload)
        .and_then(|v| v.checked_add(4));
    match expected {
        Some(e) if e == bytes.len() as u64 => {}
        Some(e) if e > bytes.len() as u64 => {
            return Err(CultureFileError::Truncated {
                path: p(),
                detail: format!(
                    "the header promises {e} bytes, the file has {}",
                    bytes.len()
                ),
            });
        }
        _ => {
            return Err(CultureFileError::Malformed {
                path: p(),
                offset: 16,
                detail: format!(
                    "payload length {payload} does not match the file size {}",
                    bytes.len()
                ),
            });
        }
    }
    let body_end = bytes.len() - 4;
    let stored = u32::from_le_bytes(bytes[body_end..].try_into().unwrap_or_default());
    let found = crc32fast::hash(&bytes[..body_end]);
    if stored != found {
        return Err(CultureFileError::Checksum {
            path: p(),
            stored,
            found,
        });
    }
    // After the checksum: a damaged header is reported as damage, not as a newer feature.
    if flags != 0 {
        return Err(CultureFileError::UnknownFlags { path: p(), flags });
    }
    let mut r = Reader {
        bytes: &bytes[..body_end],
        pos: HEADER_LEN,
        path,
    };
    let culture = r.culture()?;
    if r.pos != body_end {
        return Err(r.malformed(format!(
            "{} unexpected bytes after the synapses",
            body_end - r.pos
        )));
    }
    super::contents::check(&culture)
        .map_err(|error| CultureFileError::Impossible { path: p(), error })?;
    Ok(culture)
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn malformed(&self, detail: String) -> CultureFileError {
        CultureFileError::Malformed {
            path: self.path.to_path_buf(),
            offset: self.pos,
            detail,
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CultureFileError> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| self.malformed(format!("{what} runs past the end of the payload")))?;
        let s = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn arr<const N: usize>(&mut self, what: &str) -> Result<[u8; N], CultureFileError> {
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }

    fn u8(&mut self, what: &str) -> Result<u8, CultureFileError> {
        Ok(self.arr::<1>(what)?[0])
    }
    fn u32(&mut self, what: &str) -> Result<u32, CultureFileError> {
        Ok(u32::from_le_bytes(self.arr(what)?))
    }
    fn i32(&mut self, what: &str) -> Result<i32, CultureFileError> {
        Ok(i32::from_le_bytes(self.arr(what)?))
    }
    fn u64(&mut self, what: &str) -> Result<u64, CultureFileError> {
        Ok(u64::from_le_bytes(self.arr(what)?))
    }
    fn f32(&mut self, what: &str) -> Result<f32, CultureFileError> {
        let v = f32::from_le_bytes(self.arr(what)?);
        if !v.is_finite() {
            return Err(self.malformed(format!("{what} is not a finite number")));
        }
        Ok(v)
    }

    /// A count of items of `size` bytes each, bounded by the bytes left.
    fn count(&mut self, n: u64, size: usize, what: &str) -> Result<usize, CultureFileError> {
        let left = (self.bytes.len() - self.pos) as u64;
        if n.checked_mul(size as u64).is_none_or(|b| b > left) {
            return Err(self.malformed(format!("{what}: {n} entries do not fit in the file")));
        }
        Ok(n as usize)
    }

    fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>, CultureFileError> {
        let start = self.pos;
        let v: Vec<f32> = self
            .take(n * 4, what)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            self.pos = start + 4 * i;
            return Err(self.malformed(format!("{what}[{i}] is not a finite number")));
        }
        Ok(v)
    }

    fn u32s(&mut self, n: usize, what: &str) -> Result<Vec<u32>, CultureFileError> {
        Ok(self
            .take(n * 4, what)?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn culture(&mut self) -> Result<Culture, CultureFileError> {
        let seed = self.u64("seed")?;
        let dish_um = self.f32("dish_um")?;
        let site_um = self.f32("site_um")?;
        let cells_plated = self.u64("cells_plated")?;
        let len = self.u32("scene length")? as usize;
        let scene = self.take(len, "scene")?;
        let scene_toml = String::from_utf8(scene.to_vec())
            .map_err(|_| self.malformed("the scene is not UTF-8".into()))?;
        let n64 = self.u64("cell count")?;
        let n = self.count(n64, 9, "cells")?;
        if n > u32::MAX as usize - 1 {
            return Err(self.malformed(format!("{n} cells is more than supported")));
        }
        let x_um = self.f32s(n, "x_um")?;
        let y_um = self.f32s(n, "y_um")?;
        let kinds = self.take(n, "kind")?;
        let mut kind = Vec::with_capacity(n);
        for (i, &k) in kinds.iter().enumerate() {
            kind.push(match k {
                0 => CellKind::Excitatory,
                1 => CellKind::Inhibitory,
                other => return Err(self.malformed(format!("cell {i} has unknown type {other}"))),
            });
        }
        if (cells_plated as usize) < n {
            return Err(self.malformed(format!(
                "cells_plated {cells_plated} is less than the {n} surviving cells"
            )));
        }
        let ne = self.u32("electrode count")? as u64;
        let ne = self.count(ne, 13, "electrodes")?;
        let radius_um = self.f32("radius_um")?;
        let reference = self.i32("reference")?;
        let mut electrodes = Vec::with_capacity(ne);
        for i in 0..ne {
            let len = self.u8("electrode name length")? as usize;
            let name = self.take(len, "electrode name")?;
            let name = std::str::from_utf8(name)
                .map_err(|_| self.malformed(format!("electrode {i}: name is not UTF-8")))?
                .to_string();
            let x = self.f32("electrode x_um")?;
            let y = self.f32("electrode y_um")?;
            electrodes.push(Electrode {
                name,
                pos_um: Vec2::new(x, y),
                diameter_um: self.f32("electrode diameter_um")?,
            });
        }
        let reference = match reference {
            -1 => None,
            r if r >= 0 && (r as usize) < ne => Some(r as usize),
            r => return Err(self.malformed(format!("reference electrode {r} does not exist"))),
        };
        let m64 = self.u64("synapse count")?;
        if m64 > u32::MAX as u64 {
            return Err(self.malformed(format!("{m64} synapses is more than supported")));
        }
        self.count(n64 + 1, 4, "row_ptr")?;
        let m = self.count(m64, 10, "synapses")?;
        let row_ptr = self.u32s(n + 1, "row_ptr")?;
        let target = self.u32s(m, "target")?;
        let weight = self.f32s(m, "weight")?;
        let delay_ms: Vec<u16> = self
            .take(m * 2, "delay_ms")?
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        if row_ptr[0] != 0 || row_ptr[n] as usize != m {
            return Err(self.malformed(format!(
                "row_ptr runs from {} to {}, not 0 to the {m} synapses",
                row_ptr[0], row_ptr[n]
            )));
        }
        if let Some(i) = row_ptr.windows(2).position(|w| w[0] > w[1]) {
            return Err(self.malformed(format!("row_ptr decreases at neuron {i}")));
        }
        if let Some(s) = target.iter().position(|&t| t as usize >= n) {
            return Err(self.malformed(format!(
                "synapse {s} targets neuron {}, but there are {n}",
                target[s]
            )));
        }
        if let Some(s) = delay_ms.iter().position(|&d| d == 0) {
            return Err(self.malformed(format!("synapse {s} has a zero delay")));
        }
        Ok(Culture {
            seed,
            scene_toml,
            dish_um,
            site_um,
            cells_plated,
            cells: Cells {
                pos_um: x_um.into_iter().zip(y_um).map(Vec2::from).collect(),
                kind,
            },
            synapses: Csr {
                row_ptr,
                target,
                weight,
                delay_ms,
            },
            array: ElectrodeArray {
                electrodes,
                radius_um,
                reference,
            },
        })
    }
}
