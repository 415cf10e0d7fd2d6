//! LabVIEW Measurement (.lvm) text files: a streaming writer and a streaming reader.
//!
//! The layout is the one LabVIEW's "Write To Measurement File" (writer version 2) puts on disk,
//! (National Instruments, *LabVIEW Measurement File (.lvm)* format description, and files
//! LabVIEW writes): CR LF line ends, tab (or comma) between
//! cells, a two-cell-per-line file header closed by `***End_of_Header***` and a separator-only
//! line, a segment header whose lines are padded to the column-line width, the column line
//! `X_Value … Comment`, then one row per sample and a blank line after the rows. Numbers
//! are written as LabVIEW writes them ([`format_number`]): 6 decimals in fixed notation,
//! a 6-decimal mantissa with a signed exponent outside 1e-4 ≤ |x| < 1e7, exact binary ties in
//! fixed notation rounded toward zero. Units: x and `Delta_X` in seconds; values in the file's Y
//! unit (`Volts` by default — store DAQ-input volts, since fixed notation resolves only 1e-6 of
//! the unit). Text is ASCII only: LabVIEW reads cp1252, so the writer refuses anything
//! else rather than garble it.
//!
//! Both directions stream with bounded memory: [`LvmWriter`] formats one row at a time into a
//! reused buffer, [`LvmReader`] holds one line (at most [`MAX_LINE_BYTES`]) and hands out rows on
//! demand. The reader accepts what LabVIEW writes (X_Columns No/One/Multi, several segments,
//! repeated file headers, `***Start_Special***` blocks, comma or tab, decimal comma, LF or CR LF)
//! and turns anything else into an [`LvmError`] naming the line; it never panics on input.
//!
//! Files: `number` (the number text), `writer` ([`LvmWriter`], [`LvmWriteOptions`],
//! [`LvmWriteError`]), `reader` ([`LvmReader`], [`LvmError`]) with `header` (the file and
//! segment headers and the column line), `data` (whole files in memory: [`LvmData`],
//! [`read_lvm`], [`parse_lvm`]). Everything is reached at `crate::io::lvm::*`. This file holds
//! the vocabulary both directions share: the marker cells, [`Separator`] and [`XColumns`].

mod data;
mod header;
mod number;
mod reader;
#[cfg(test)]
mod test_support;
mod writer;

pub use data::{LvmData, parse_lvm, read_lvm};
pub use number::{format_number, recorded_value};
pub use reader::{LvmError, LvmReader, MAX_LINE_BYTES};
pub use writer::{LvmWriteError, LvmWriteOptions, LvmWriter};

/// Row 0, cell 0 of every LVM file.
const MAGIC: &[u8] = b"LabVIEW Measurement";
const END_OF_HEADER: &[u8] = b"***End_of_Header***";
const START_SPECIAL: &[u8] = b"***Start_Special***";
const END_SPECIAL: &[u8] = b"***End_Special***";
const X_VALUE: &[u8] = b"X_Value";
const COMMENT: &[u8] = b"Comment";
const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// Cell separator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Separator {
    #[default]
    Tab,
    Comma,
}

impl Separator {
    fn byte(self) -> u8 {
        match self {
            Separator::Tab => b'\t',
            Separator::Comma => b',',
        }
    }

    /// The value of the `Separator` header tag.
    fn tag_value(self) -> &'static str {
        match self {
            Separator::Tab => "Tab",
            Separator::Comma => "Comma",
        }
    }
}

/// X column layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum XColumns {
    /// No x stored; row cell 0 is empty, x = X0 + i·Delta_X.
    No,
    /// One x column before the channels.
    #[default]
    One,
    /// An x column before every channel.
    Multi,
}

impl XColumns {
    fn tag_value(self) -> &'static str {
        match self {
            XColumns::No => "No",
            XColumns::One => "One",
            XColumns::Multi => "Multi",
        }
    }

    /// Column-line width W for `n` channels, the Comment column included.
    fn width(self, n: usize) -> usize {
        match self {
            XColumns::No | XColumns::One => n + 2,
            XColumns::Multi => 2 * n + 1,
        }
    }
}
