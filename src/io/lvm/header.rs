//! The header parts of an LVM file, as the reader meets them: the file header (separator,
//! decimal separator, X columns), `***Start_Special***` blocks, a segment header (`Channels`,
//! `Delta_X` in seconds) and the column line (channel names, row layout). A second `impl` of
//! [`LvmReader`], kept apart from the line and row handling in `reader`.

use std::io::BufRead;

use super::reader::{LineKind, LvmError, LvmReader, parse_cell, quote};
use super::{COMMENT, END_OF_HEADER, END_SPECIAL, X_VALUE, XColumns};

/// Longest file header the reader accepts (lines); LabVIEW writes about a dozen.
const MAX_FILE_HEADER_LINES: usize = 1000;

impl<R: BufRead> LvmReader<R> {
    /// `buf` holds the `LabVIEW Measurement` line; read up to `***End_of_Header***`.
    pub(super) fn read_file_header(&mut self) -> Result<(), LvmError> {
        let start = self.line_no;
        let mut lines: Vec<(usize, Vec<u8>)> = Vec::new();
        loop {
            if !self.read_line()? {
                return Err(self.error_at(
                    self.line_no.max(1),
                    format!(
                        "missing ***End_of_Header***: the file header that starts on line \
                         {start} runs to the end of the file"
                    ),
                ));
            }
            if self.buf.starts_with(END_OF_HEADER) {
                break;
            }
            if lines.len() >= MAX_FILE_HEADER_LINES {
                return Err(self.error(format!(
                    "missing ***End_of_Header***: none within {MAX_FILE_HEADER_LINES} lines of \
                     the file header that starts on line {start}"
                )));
            }
            lines.push((self.line_no, self.buf.clone()));
        }
        // The separator first: the other lines are split with it. The character right after
        // the word is the one in use; the value names it ("Tab", "Comma" or the character).
        self.sep = b'\t';
        self.point = b'.';
        self.x_columns = XColumns::One;
        for (line, text) in &lines {
            if let Some(rest) = text.strip_prefix(b"Separator")
                && let Some((&used, value)) = rest.split_first()
            {
                self.sep = match value {
                    b"Tab" => b'\t',
                    b"Comma" => b',',
                    [c] => *c,
                    _ => used,
                };
                if matches!(self.sep, b'\r' | b'\n') || !self.sep.is_ascii() {
                    return Err(
                        self.error_at(*line, format!("unsupported Separator {}", quote(value)))
                    );
                }
            }
        }
        let sep = self.sep;
        for (line, text) in &lines {
            let mut cells = text.split(|&b| b == sep);
            let tag = cells.next().unwrap_or(&[]);
            let value = cells.next().unwrap_or(&[]);
            match tag {
                b"Decimal_Separator" => {
                    self.point = match value {
                        b"." => b'.',
                        b"," => b',',
                        _ => {
                            return Err(self.error_at(
                                *line,
                                format!(
                                    "unsupported Decimal_Separator {} (expected . or ,)",
                                    quote(value)
                                ),
                            ));
                        }
                    }
                }
                b"X_Columns" => {
                    self.x_columns = match value {
                        b"No" => XColumns::No,
                        b"One" => XColumns::One,
                        b"Multi" => XColumns::Multi,
                        _ => {
                            return Err(self.error_at(
                                *line,
                                format!(
                                    "unsupported X_Columns {} (expected No, One or Multi)",
                                    quote(value)
                                ),
                            ));
                        }
                    }
                }
                _ => {}
            }
        }
        if self.point == self.sep {
            return Err(self.error("the Decimal_Separator is also the cell separator".to_string()));
        }
        Ok(())
    }

    pub(super) fn skip_special(&mut self) -> Result<(), LvmError> {
        let start = self.line_no;
        loop {
            if !self.read_line()? {
                return Err(self.error_at(
                    self.line_no.max(1),
                    format!(
                        "***Start_Special*** on line {start} has no ***End_Special*** before \
                         the end of the file"
                    ),
                ));
            }
            if self.first_cell() == END_SPECIAL {
                return Ok(());
            }
        }
    }

    /// `buf` holds the first segment-header line; read through its `***End_of_Header***`.
    /// Returns the `Channels` value and its line, if present.
    pub(super) fn read_segment_header(&mut self) -> Result<Option<(usize, usize)>, LvmError> {
        let start = self.line_no;
        let mut declared = None;
        loop {
            let sep = self.sep;
            let mut cells = self.buf.split(|&b| b == sep);
            let tag = cells.next().unwrap_or(&[]);
            match tag {
                END_OF_HEADER => return Ok(declared),
                b"Channels" => {
                    let value = cells.next().unwrap_or(&[]);
                    let count = std::str::from_utf8(value)
                        .ok()
                        .and_then(|s| s.trim().parse::<usize>().ok())
                        .filter(|&c| c > 0);
                    match count {
                        Some(c) => declared = Some((c, self.line_no)),
                        None => {
                            return Err(self.error(format!(
                                "Channels {} is not a positive whole number",
                                quote(value)
                            )));
                        }
                    }
                }
                b"Delta_X" => self.read_delta_x()?,
                _ => {}
            }
            if !self.read_line()? {
                return Err(self.error_at(
                    self.line_no.max(1),
                    format!(
                        "missing ***End_of_Header***: the segment header that starts on line \
                         {start} runs to the end of the file"
                    ),
                ));
            }
        }
    }

    /// `buf` holds a `Delta_X` line: every non-empty cell must hold the same positive number,
    /// equal to the first segment's.
    fn read_delta_x(&mut self) -> Result<(), LvmError> {
        let sep = self.sep;
        let mut first: Option<f64> = None;
        for cell in self.buf.split(|&b| b == sep).skip(1) {
            if cell.iter().all(|&b| b == b' ') {
                continue;
            }
            let value = parse_cell(cell, self.point, &mut self.scratch)
                .filter(|v| v.is_finite() && *v > 0.0);
            let Some(v) = value else {
                return Err(self.error(format!("Delta_X {} is not a positive number", quote(cell))));
            };
            match first {
                None => first = Some(v),
                Some(f) if f != v => {
                    return Err(self.error(format!(
                        "inconsistent Delta_X: {} next to {f} (channels with different sample \
                         spacing are not supported)",
                        quote(cell)
                    )));
                }
                Some(_) => {}
            }
        }
        if let Some(v) = first {
            match self.delta_x {
                None => {
                    self.delta_x = Some(v);
                    self.delta_x_line = self.line_no;
                }
                Some(d) if d != v => {
                    return Err(self.error(format!(
                        "inconsistent Delta_X: {v} here but {d} on line {}",
                        self.delta_x_line
                    )));
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// After a segment header: skip blank lines, then the column line must follow.
    pub(super) fn expect_column_line(
        &mut self,
        declared: Option<(usize, usize)>,
    ) -> Result<(), LvmError> {
        let header_end = self.line_no;
        loop {
            if !self.read_line()? {
                return Err(self.error_at(
                    self.line_no.max(1),
                    format!(
                        "no column line (X_Value …): the file ends after the segment header \
                         that closes on line {header_end}"
                    ),
                ));
            }
            match self.classify() {
                LineKind::Blank => continue,
                LineKind::ColumnLine => return self.parse_column_line(declared),
                _ => {
                    return Err(self.error(format!(
                        "expected the column line (X_Value, channel names, Comment) after the \
                         segment header, found {}",
                        quote(&self.buf)
                    )));
                }
            }
        }
    }

    /// `buf` holds a column line: take the channel names and the row layout from it.
    pub(super) fn parse_column_line(
        &mut self,
        declared: Option<(usize, usize)>,
    ) -> Result<(), LvmError> {
        let sep = self.sep;
        let mut cells: Vec<&[u8]> = self.buf.split(|&b| b == sep).collect();
        while cells.len() > 1 && cells.last().is_some_and(|c| c.is_empty()) {
            cells.pop();
        }
        let has_comment = cells.len() > 1 && cells.last() == Some(&COMMENT);
        let width = cells.len();
        let region = if has_comment {
            &cells[..cells.len() - 1]
        } else {
            &cells[..]
        };
        let layout = self.x_columns;
        let mut names: Vec<String> = Vec::new();
        match layout {
            XColumns::No | XColumns::One => {
                for name in region.iter().skip(1) {
                    names.push(String::from_utf8_lossy(name).into_owned());
                }
            }
            XColumns::Multi => {
                for (i, pair) in region.chunks(2).enumerate() {
                    if pair.first() != Some(&X_VALUE) || pair.len() != 2 {
                        return Err(self.error(format!(
                            "X_Columns is Multi, so the column line needs X_Value before every \
                             channel name; cell {} does not fit",
                            2 * i + 1
                        )));
                    }
                    names.push(String::from_utf8_lossy(pair[1]).into_owned());
                }
            }
        }
        if names.is_empty() {
            return Err(self.error("the column line names no channels".to_string()));
        }
        if let Some(k) = names.iter().position(String::is_empty) {
            return Err(self.error(format!(
                "the column line has an empty name for channel {}",
                k + 1
            )));
        }
        if let Some((count, line)) = declared
            && count != names.len()
        {
            return Err(self.error(format!(
                "the column line names {} channels but Channels on line {line} says {count}",
                names.len()
            )));
        }
        if self.segments == 0 {
            self.channels = names;
        } else if names != self.channels {
            let message = match names.iter().zip(&self.channels).position(|(a, b)| a != b) {
                Some(k) => format!(
                    "segment {} changes the channels: channel {} is \"{}\" here but \"{}\" in \
                     the first segment",
                    self.segments + 1,
                    k + 1,
                    names[k],
                    self.channels[k]
                ),
                None => format!(
                    "segment {} has {} channels but the first segment has {}",
                    self.segments + 1,
                    names.len(),
                    self.channels.len()
                ),
            };
            return Err(self.error(message));
        }
        self.layout = layout;
        self.width = width;
        self.has_comment = has_comment;
        self.column_line = self.line_no;
        self.segments += 1;
        Ok(())
    }
}
