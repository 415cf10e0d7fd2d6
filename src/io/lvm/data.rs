//! Whole LVM files in memory ([`LvmData`]: one column per channel, all segments concatenated),
//! read through the streaming reader: [`read_lvm`] for a path, [`parse_lvm`] for text. Units:
//! `delta_x` in seconds, samples in the file's Y unit.

use std::io::BufRead;
use std::path::Path;

use super::reader::{LvmError, LvmReader};

/// A whole LVM file in memory, one column per channel.
#[derive(Debug, Clone, PartialEq)]
pub struct LvmData {
    /// Channel names, in file order.
    pub channels: Vec<String>,
    /// Seconds per sample (`Delta_X`; 1.0 if absent).
    pub delta_x: f64,
    /// Segments (column lines) in the file.
    pub segments: usize,
    /// `columns[k][i]`: sample i of channel k, all segments concatenated; NaN where missing.
    pub columns: Vec<Vec<f64>>,
}

impl LvmData {
    /// The samples of the channel named `name`.
    pub fn channel(&self, name: &str) -> Option<&[f64]> {
        let k = self.channels.iter().position(|c| c == name)?;
        self.columns.get(k).map(Vec::as_slice)
    }

    /// Samples per channel.
    pub fn samples(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }
}

pub(super) fn collect<R: BufRead>(mut reader: LvmReader<R>) -> Result<LvmData, LvmError> {
    let mut columns = vec![Vec::new(); reader.channels().len()];
    let mut row = Vec::with_capacity(columns.len());
    while reader.next_row(&mut row)? {
        for (column, &v) in columns.iter_mut().zip(&row) {
            column.push(v);
        }
    }
    Ok(LvmData {
        channels: reader.channels().to_vec(),
        delta_x: reader.delta_x(),
        segments: reader.segments(),
        columns,
    })
}

/// Read a whole LVM file.
pub fn read_lvm(path: &Path) -> Result<LvmData, LvmError> {
    collect(LvmReader::open(path)?)
}

/// Parse LVM text already in memory (messages name it `<text>`).
pub fn parse_lvm(text: &str) -> Result<LvmData, LvmError> {
    collect(LvmReader::new(text.as_bytes(), "<text>")?)
}
