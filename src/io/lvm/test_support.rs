//! Test fixtures shared by the LVM unit tests: the sample recording and its generator
//! (`tests/fixtures/lvm`), the sample's lines for edits, a parse that reports the line of an
//! error, and a seeded xorshift for values.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::{LvmData, LvmError, LvmReader, data::collect};

pub(super) const SAMPLE: &str = "lvm/mea60_1kHz_2s.lvm";
pub(super) const GENERATOR: &str = "lvm/make_mea_lvm.py";

/// The fixtures folder, `tests/fixtures` (`CULTURESIM_FIXTURES` overrides).
pub(super) fn reference_dir() -> PathBuf {
    let dir = std::env::var_os("CULTURESIM_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures"));
    assert!(
        dir.join(SAMPLE).is_file(),
        "the LVM fixture {SAMPLE} is missing under {}",
        dir.display()
    );
    dir
}

pub(super) fn sample_bytes() -> Vec<u8> {
    std::fs::read(reference_dir().join(SAMPLE)).expect("read the sample LVM file")
}

/// Run make_mea_lvm.py into `dir`; python3 must exist (the test fails, loudly, without it).
pub(super) fn generate(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let script = reference_dir().join(GENERATOR);
    let result = Command::new("python3")
        .arg(&script)
        .arg(&out)
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "python3 is needed to generate LVM fixtures with {} but could not be \
                 started: {e}",
                script.display()
            )
        });
    assert!(
        result.status.success(),
        "make_mea_lvm.py {args:?} failed: {}",
        String::from_utf8_lossy(&result.stderr)
    );
    out
}

pub(super) fn parse_bytes(bytes: &[u8]) -> Result<LvmData, LvmError> {
    collect(LvmReader::new(bytes, "<bytes>")?)
}

pub(super) fn parse_err(bytes: &[u8]) -> (usize, String) {
    match parse_bytes(bytes) {
        Ok(d) => panic!(
            "expected an error, got {} channels x {} samples",
            d.channels.len(),
            d.samples()
        ),
        Err(LvmError::Parse { line, message, .. }) => (line, message),
        Err(e) => panic!("expected a parse error, got {e}"),
    }
}

/// The sample's lines (CR LF removed), for edits.
pub(super) fn sample_lines() -> Vec<String> {
    let text = String::from_utf8(sample_bytes()).expect("sample is ASCII");
    text.split("\r\n").map(str::to_string).collect()
}

pub(super) fn join_crlf(lines: &[String]) -> Vec<u8> {
    lines.join("\r\n").into_bytes()
}

pub(super) struct XorShift(pub(super) u64);
impl XorShift {
    pub(super) fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in [-1, 1).
    pub(super) fn signed_unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

pub(super) fn label_order() -> Vec<String> {
    let mut v = Vec::new();
    for c in 1..=8 {
        for r in 1..=8 {
            let name = format!("{c}{r}");
            if !["11", "18", "81", "88"].contains(&name.as_str()) {
                v.push(name);
            }
        }
    }
    v
}
