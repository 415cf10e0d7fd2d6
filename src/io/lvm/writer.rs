//! The streaming LVM writer ([`LvmWriter`]) and what it is given: [`LvmWriteOptions`] and the
//! [`LvmWriteError`]s it refuses input with. It writes the file header, one segment header and
//! the column line up front, then formats one row at a time into a reused buffer (bounded
//! memory). Units: `Delta_X` and x in seconds, values in the options' Y unit.

use std::io::{self, BufWriter, Write};

use super::number::{format_x0, push_number, push_u64};
use super::{COMMENT, END_OF_HEADER, MAGIC, Separator, X_VALUE, XColumns};

/// Options for writing.
#[derive(Debug, Clone, PartialEq)]
pub struct LvmWriteOptions {
    /// Cell separator; default tab.
    pub separator: Separator,
    /// Write `,` as the decimal separator (numbers and `Time`); needs a tab separator.
    pub decimal_comma: bool,
    /// X column layout; default One.
    pub x_columns: XColumns,
    /// Start date, `YYYY/MM/DD`.
    pub date: String,
    /// Start time, `HH:MM:SS.ffffff` (any number of fraction digits, written with `.` here).
    pub time: String,
    /// `Operator` header value; default "culturesim".
    pub operator: String,
    /// `Description` header line (after `Operator`), escaped like a comment.
    pub description: Option<String>,
    /// Written, escaped, in the first data row's Comment cell.
    pub comment: Option<String>,
    /// `Y_Unit_Label` of every channel; default "Volts". Empty: the line is left out, as
    /// LabVIEW 2026 does for channels without a unit.
    pub y_unit: String,
}

impl Default for LvmWriteOptions {
    fn default() -> Self {
        LvmWriteOptions {
            separator: Separator::Tab,
            decimal_comma: false,
            x_columns: XColumns::One,
            date: "1904/01/01".into(),
            time: "00:00:00.000000".into(),
            operator: "culturesim".into(),
            description: None,
            comment: None,
            y_unit: "Volts".into(),
        }
    }
}

/// Why an LVM file could not be written. The writer knows no path: callers name the file.
/// Every variant but [`LvmWriteError::Io`] is bad input to the writer
/// ([`io::ErrorKind::InvalidInput`], see [`LvmWriteError::kind`]); the file is not valid LVM.
#[derive(Debug, thiserror::Error)]
pub enum LvmWriteError {
    /// `decimal_comma` with [`Separator::Comma`](super::Separator::Comma).
    #[error(
        "LVM: a decimal comma needs the tab separator (with a comma separator every number would split in two)"
    )]
    DecimalCommaNeedsTab,
    /// An empty channel list.
    #[error("LVM: at least one channel is needed")]
    NoChannels,
    /// Channel `channel` (0-based, in the order given) has an empty name.
    #[error("LVM channel name is empty")]
    EmptyChannelName { channel: usize },
    /// `what` (a channel name, the operator, the Y unit, the description or comment) holds a
    /// character outside ASCII.
    #[error("LVM {what} {text:?} is not ASCII (LabVIEW reads cp1252)")]
    NotAscii { what: &'static str, text: String },
    /// A header or column-line cell holds a control character or the separator.
    #[error(
        "LVM {what} {text:?} contains byte 0x{byte:02X} (a control character or the separator)"
    )]
    ForbiddenByte {
        what: &'static str,
        text: String,
        byte: u8,
    },
    /// `Delta_X` (s) not finite and positive.
    #[error("LVM Delta_X must be finite and positive, not {0}")]
    DeltaX(f64),
    /// The start date is not `YYYY/MM/DD`.
    #[error("LVM date {0:?} is not YYYY/MM/DD")]
    Date(String),
    /// The start time is not `HH:MM:SS[.f…]`.
    #[error("LVM time {0:?} is not HH:MM:SS.ffffff")]
    Time(String),
    /// Row `row` (0-based) has `values` values for `channels` channels.
    #[error("LVM row {row}: {values} values for {channels} channels")]
    RowWidth {
        row: u64,
        values: usize,
        channels: usize,
    },
    /// Row `row` (0-based) is one more than the `Samples` the header promised.
    #[error("LVM row {row}: the header promised Samples {samples}")]
    TooManyRows { row: u64, samples: u64 },
    /// Finished after `rows` rows, fewer than the header's `Samples`.
    #[error("LVM: {rows} rows written but the header says Samples {samples}")]
    TooFewRows { rows: u64, samples: u64 },
    /// The inner writer failed.
    #[error(transparent)]
    Io(#[from] io::Error),
}

impl LvmWriteError {
    /// The [`io::ErrorKind`] the writer reported before it had typed errors: `InvalidInput` for
    /// bad input, the inner error's kind for [`LvmWriteError::Io`].
    pub fn kind(&self) -> io::ErrorKind {
        match self {
            LvmWriteError::Io(e) => e.kind(),
            _ => io::ErrorKind::InvalidInput,
        }
    }
}

/// A header or column-line cell: ASCII, no control characters, no separator.
fn check_cell(what: &'static str, text: &str, sep: u8) -> Result<(), LvmWriteError> {
    check_ascii(what, text)?;
    if let Some(byte) = text.bytes().find(|&b| b < 0x20 || b == 0x7f || b == sep) {
        return Err(LvmWriteError::ForbiddenByte {
            what,
            text: text.to_string(),
            byte,
        });
    }
    Ok(())
}

fn check_ascii(what: &'static str, text: &str) -> Result<(), LvmWriteError> {
    if text.is_ascii() {
        Ok(())
    } else {
        Err(LvmWriteError::NotAscii {
            what,
            text: text.to_string(),
        })
    }
}

/// Comment/Description escaping: `\` → `\\`, control characters → `\XX` hex. The
/// separator is escaped too (`\2C` for a comma), so the row keeps its cell count; LabVIEW's
/// handling of a comma in a comma-separated comment is not known.
fn escape_text(what: &'static str, text: &str, sep: u8) -> Result<Vec<u8>, LvmWriteError> {
    check_ascii(what, text)?;
    let mut out = Vec::with_capacity(text.len());
    for b in text.bytes() {
        if b == b'\\' {
            out.extend_from_slice(b"\\\\");
        } else if b < 0x20 || b == 0x7f || b == sep {
            const HEX: &[u8; 16] = b"0123456789ABCDEF";
            out.extend_from_slice(&[b'\\', HEX[usize::from(b >> 4)], HEX[usize::from(b & 15)]]);
        } else {
            out.push(b);
        }
    }
    Ok(out)
}

fn check_date(date: &str) -> Result<(), LvmWriteError> {
    let b = date.as_bytes();
    let ok = b.len() == 10
        && b.iter().enumerate().all(|(i, &c)| {
            if i == 4 || i == 7 {
                c == b'/'
            } else {
                c.is_ascii_digit()
            }
        });
    if ok {
        Ok(())
    } else {
        Err(LvmWriteError::Date(date.to_string()))
    }
}

fn check_time(time: &str) -> Result<(), LvmWriteError> {
    let b = time.as_bytes();
    let clock = b.len() >= 8
        && b.iter().take(8).enumerate().all(|(i, &c)| {
            if i == 2 || i == 5 {
                c == b':'
            } else {
                c.is_ascii_digit()
            }
        });
    let fraction = match b.get(8..) {
        Some([]) => true,
        Some([b'.', digits @ ..]) => !digits.is_empty() && digits.iter().all(u8::is_ascii_digit),
        _ => false,
    };
    if clock && fraction {
        Ok(())
    } else {
        Err(LvmWriteError::Time(time.to_string()))
    }
}

/// Streaming writer: header written by [`LvmWriter::new`], then one row per sample, bounded
/// memory.
///
/// One segment (`Multi_Headings No`), `Samples` = the `samples` given up front, X0 = 0,
/// `Delta_X` = `delta_x_s`. The x of row i is i·`delta_x_s`. Lines end CR LF; cell counts follow
/// the segment header and the skeleton of a LabVIEW file; [`LvmWriter::finish`] writes the blank line after the rows.
pub struct LvmWriter<W: Write> {
    out: BufWriter<W>,
    sep: u8,
    point: u8,
    x_columns: XColumns,
    channels: usize,
    delta_x_s: f64,
    samples: u64,
    rows: u64,
    /// Escaped comment for the first row; None when there is none.
    comment: Option<Vec<u8>>,
    /// Reused row text.
    line: Vec<u8>,
    /// Reused x text (Multi writes it before every channel).
    x_text: Vec<u8>,
}

impl<W: Write> LvmWriter<W> {
    /// Validate the options and write the file header, segment header and column line.
    ///
    /// Errors ([`LvmWriteError`], all of [`io::ErrorKind::InvalidInput`] but `Io`): no channels;
    /// a channel name, operator or unit that is empty (names only), not ASCII, or holds a control
    /// character or the separator; `delta_x_s` not finite and positive; date or time malformed;
    /// decimal comma with a comma separator.
    pub fn new(
        w: W,
        channels: &[String],
        delta_x_s: f64,
        samples: u64,
        opts: &LvmWriteOptions,
    ) -> Result<Self, LvmWriteError> {
        let sep = opts.separator.byte();
        let point = if opts.decimal_comma { b',' } else { b'.' };
        if sep == point {
            return Err(LvmWriteError::DecimalCommaNeedsTab);
        }
        if channels.is_empty() {
            return Err(LvmWriteError::NoChannels);
        }
        for (channel, name) in channels.iter().enumerate() {
            if name.is_empty() {
                return Err(LvmWriteError::EmptyChannelName { channel });
            }
            check_cell("channel name", name, sep)?;
        }
        if !(delta_x_s.is_finite() && delta_x_s > 0.0) {
            return Err(LvmWriteError::DeltaX(delta_x_s));
        }
        check_cell("operator", &opts.operator, sep)?;
        check_cell("Y unit", &opts.y_unit, sep)?;
        check_date(&opts.date)?;
        check_time(&opts.time)?;
        let description = match &opts.description {
            Some(d) => Some(escape_text("description", d, sep)?),
            None => None,
        };
        let comment = match &opts.comment {
            Some(c) if !c.is_empty() => Some(escape_text("comment", c, sep)?),
            _ => None,
        };
        let time: Vec<u8> = opts
            .time
            .bytes()
            .map(|b| if b == b'.' { point } else { b })
            .collect();

        let n = channels.len();
        let multi = opts.x_columns == XColumns::Multi;
        let width = opts.x_columns.width(n);
        let mut h: Vec<u8> = Vec::with_capacity(64 * (width + 16));
        let crlf = |h: &mut Vec<u8>| h.extend_from_slice(b"\r\n");
        let tag_line = |h: &mut Vec<u8>, tag: &[u8], value: &[u8]| {
            h.extend_from_slice(tag);
            h.push(sep);
            h.extend_from_slice(value);
            h.extend_from_slice(b"\r\n");
        };
        // The file header: exactly two cells per line (readers such as `lvm_read` count them).
        tag_line(&mut h, MAGIC, b"");
        tag_line(&mut h, b"Writer_Version", b"2");
        tag_line(&mut h, b"Reader_Version", b"2");
        tag_line(&mut h, b"Separator", opts.separator.tag_value().as_bytes());
        tag_line(&mut h, b"Decimal_Separator", &[point]);
        tag_line(&mut h, b"Multi_Headings", b"No");
        tag_line(&mut h, b"X_Columns", opts.x_columns.tag_value().as_bytes());
        tag_line(&mut h, b"Time_Pref", b"Relative");
        tag_line(&mut h, b"Operator", opts.operator.as_bytes());
        if let Some(d) = &description {
            tag_line(&mut h, b"Description", d);
        }
        tag_line(&mut h, b"Date", opts.date.as_bytes());
        tag_line(&mut h, b"Time", &time);
        tag_line(&mut h, END_OF_HEADER, b"");
        // The separator-only line that opens the segment (lvm_read pitfall 3).
        h.push(sep);
        crlf(&mut h);

        // The segment header: every line padded to the column-line width W.
        let pad_to = |h: &mut Vec<u8>, cells: usize| {
            h.extend(std::iter::repeat_n(sep, width.saturating_sub(cells)));
            h.extend_from_slice(b"\r\n");
        };
        let per_channel = |h: &mut Vec<u8>, tag: &[u8], value: &[u8]| {
            h.extend_from_slice(tag);
            let mut cells = 1;
            for k in 0..n {
                if multi && k > 0 {
                    h.push(sep); // the empty X cell before channel k
                    cells += 1;
                }
                h.push(sep);
                h.extend_from_slice(value);
                cells += 1;
            }
            pad_to(h, cells);
        };
        h.extend_from_slice(b"Channels");
        h.push(sep);
        push_u64(&mut h, n as u64);
        pad_to(&mut h, 2);
        per_channel(&mut h, b"Samples", samples.to_string().as_bytes());
        per_channel(&mut h, b"Date", opts.date.as_bytes());
        per_channel(&mut h, b"Time", &time);
        if !opts.y_unit.is_empty() {
            per_channel(&mut h, b"Y_Unit_Label", opts.y_unit.as_bytes());
        }
        per_channel(&mut h, b"X_Dimension", b"Time");
        per_channel(&mut h, b"X0", &format_x0(0.0, point));
        let mut dx = Vec::new();
        push_number(&mut dx, delta_x_s, point);
        per_channel(&mut h, b"Delta_X", &dx);
        h.extend_from_slice(END_OF_HEADER);
        pad_to(&mut h, 1);

        // The column line.
        for (k, name) in channels.iter().enumerate() {
            if k == 0 || multi {
                if k > 0 {
                    h.push(sep);
                }
                h.extend_from_slice(X_VALUE);
            }
            h.push(sep);
            h.extend_from_slice(name.as_bytes());
        }
        h.push(sep);
        h.extend_from_slice(COMMENT);
        crlf(&mut h);

        let mut out = BufWriter::with_capacity(1 << 16, w);
        out.write_all(&h)?;
        Ok(LvmWriter {
            out,
            sep,
            point,
            x_columns: opts.x_columns,
            channels: n,
            delta_x_s,
            samples,
            rows: 0,
            comment,
            line: Vec::with_capacity(16 * width),
            x_text: Vec::with_capacity(24),
        })
    }

    /// Write one row: one value per channel, in the order of `channels`. NaN is written `NaN`.
    ///
    /// Errors: the wrong number of values ([`LvmWriteError::RowWidth`]), more rows than
    /// `samples` ([`LvmWriteError::TooManyRows`]), or the inner writer's.
    pub fn write_row(&mut self, values: &[f64]) -> Result<(), LvmWriteError> {
        if values.len() != self.channels {
            return Err(LvmWriteError::RowWidth {
                row: self.rows,
                values: values.len(),
                channels: self.channels,
            });
        }
        if self.rows >= self.samples {
            return Err(LvmWriteError::TooManyRows {
                row: self.rows,
                samples: self.samples,
            });
        }
        let (sep, point) = (self.sep, self.point);
        let x = self.rows as f64 * self.delta_x_s;
        self.line.clear();
        match self.x_columns {
            XColumns::No => {
                for &v in values {
                    self.line.push(sep);
                    push_number(&mut self.line, v, point);
                }
            }
            XColumns::One => {
                push_number(&mut self.line, x, point);
                for &v in values {
                    self.line.push(sep);
                    push_number(&mut self.line, v, point);
                }
            }
            XColumns::Multi => {
                self.x_text.clear();
                push_number(&mut self.x_text, x, point);
                for (k, &v) in values.iter().enumerate() {
                    if k > 0 {
                        self.line.push(sep);
                    }
                    self.line.extend_from_slice(&self.x_text);
                    self.line.push(sep);
                    push_number(&mut self.line, v, point);
                }
            }
        }
        if self.rows == 0
            && let Some(c) = &self.comment
        {
            self.line.push(sep);
            self.line.extend_from_slice(c);
        }
        self.line.extend_from_slice(b"\r\n");
        self.out.write_all(&self.line)?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far.
    pub fn rows_written(&self) -> u64 {
        self.rows
    }

    /// Write the blank line that closes the segment, flush, and hand back the inner writer.
    ///
    /// Fewer rows than `samples` is [`LvmWriteError::TooFewRows`], returned after the file has
    /// been completed and flushed (its `Samples` then overstates the rows).
    pub fn finish(mut self) -> Result<W, LvmWriteError> {
        self.out.write_all(b"\r\n")?;
        self.out.flush()?;
        let (rows, samples) = (self.rows, self.samples);
        let w = self.out.into_inner().map_err(|e| e.into_error())?;
        if rows < samples {
            return Err(LvmWriteError::TooFewRows { rows, samples });
        }
        Ok(w)
    }
}

#[cfg(test)]
mod tests {
    //! Pins: the writer against the sample file byte for byte and against the skeleton of a LabVIEW file in
    //! every layout, round trips through the reader within 5e-7, and bad input refused.

    use super::*;
    use crate::io::lvm::test_support::*;

    /// The value of a two-cell file-header line of the sample.
    fn header_value(lines: &[String], tag: &str) -> Option<String> {
        let prefix = format!("{tag}\t");
        lines
            .iter()
            .take_while(|l| !l.starts_with("***End_of_Header***"))
            .find_map(|l| l.strip_prefix(&prefix).map(str::to_string))
    }

    #[test]
    fn writer_reproduces_the_sample_byte_for_byte() {
        let bytes = sample_bytes();
        let data = parse_bytes(&bytes).expect("parse sample");
        let lines = sample_lines();
        let get = |tag: &str| header_value(&lines, tag).unwrap_or_else(|| panic!("no {tag}"));
        assert_eq!(get("Separator"), "Tab");
        assert_eq!(get("Decimal_Separator"), ".");
        assert_eq!(get("X_Columns"), "One");
        assert_eq!(header_value(&lines, "Description"), None);
        let opts = LvmWriteOptions {
            date: get("Date"),
            time: get("Time"),
            operator: get("Operator"),
            y_unit: "Volts".into(),
            ..LvmWriteOptions::default()
        };
        let mut w = LvmWriter::new(
            Vec::new(),
            &data.channels,
            data.delta_x,
            data.samples() as u64,
            &opts,
        )
        .expect("writer");
        let mut row = vec![0.0; data.channels.len()];
        for i in 0..data.samples() {
            for (slot, column) in row.iter_mut().zip(&data.columns) {
                *slot = column[i];
            }
            w.write_row(&row).expect("row");
        }
        assert_eq!(w.rows_written(), 2000);
        let ours = w.finish().expect("finish");
        if ours != bytes {
            let a = String::from_utf8_lossy(&ours);
            let b = String::from_utf8_lossy(&bytes);
            for (i, (x, y)) in a.split("\r\n").zip(b.split("\r\n")).enumerate() {
                assert_eq!(x, y, "line {} differs", i + 1);
            }
            panic!(
                "lengths differ: ours {} bytes, sample {}",
                ours.len(),
                bytes.len()
            );
        }
    }

    fn round_trip(opts: &LvmWriteOptions, channels: usize, rows: usize, seed: u64) {
        let names: Vec<String> = (0..channels).map(|k| format!("ch{k}")).collect();
        let mut rng = XorShift(seed);
        let values: Vec<Vec<f64>> = (0..rows)
            .map(|_| (0..channels).map(|_| rng.signed_unit()).collect())
            .collect();
        let mut w =
            LvmWriter::new(Vec::new(), &names, 1.0 / 25_000.0, rows as u64, opts).expect("writer");
        for r in &values {
            w.write_row(r).expect("row");
        }
        let bytes = w.finish().expect("finish");
        // Every line ends CR LF and the file ends with the blank line.
        assert!(bytes.ends_with(b"\r\n\r\n"));
        assert!(bytes.windows(2).all(|p| p[1] != b'\n' || p[0] == b'\r'));
        let data = parse_bytes(&bytes).unwrap_or_else(|e| panic!("{opts:?}: {e}"));
        assert_eq!(data.channels, names);
        assert_eq!(data.samples(), rows);
        assert_eq!(data.segments, 1);
        assert_eq!(data.delta_x, 4e-5);
        for (i, r) in values.iter().enumerate() {
            for (k, &v) in r.iter().enumerate() {
                let got = data.columns[k][i];
                assert!(
                    (got - v).abs() <= 5e-7,
                    "{opts:?} row {i} ch {k}: {v} -> {got}"
                );
            }
        }
    }

    #[test]
    fn round_trip_every_layout() {
        for x_columns in [XColumns::No, XColumns::One, XColumns::Multi] {
            for (separator, decimal_comma) in [
                (Separator::Tab, false),
                (Separator::Tab, true),
                (Separator::Comma, false),
            ] {
                let opts = LvmWriteOptions {
                    separator,
                    decimal_comma,
                    x_columns,
                    date: "2025/03/04".into(),
                    time: "10:11:12.5".into(),
                    description: Some("a\tb, c\\d\r\ne".into()),
                    comment: Some("first, row\tcomment \\".into()),
                    ..LvmWriteOptions::default()
                };
                round_trip(&opts, 7, 300, 42 + x_columns as u64);
            }
        }
    }

    #[test]
    fn writer_layout_follows_the_skeleton() {
        let names = vec!["12".to_string(), "13".to_string()];
        let opts = LvmWriteOptions {
            x_columns: XColumns::Multi,
            operator: "sim".into(),
            date: "2024/01/01".into(),
            time: "12:00:00.000000".into(),
            description: Some("two\\lines\r\nhere".into()),
            comment: Some("hi".into()),
            ..LvmWriteOptions::default()
        };
        let mut w = LvmWriter::new(Vec::new(), &names, 0.001, 2, &opts).expect("writer");
        w.write_row(&[-0.002441, f64::NAN]).expect("row");
        w.write_row(&[0.0234375, 1e-5]).expect("row");
        let text = String::from_utf8(w.finish().expect("finish")).expect("ASCII");
        let want = "LabVIEW Measurement\t\r\nWriter_Version\t2\r\nReader_Version\t2\r\n\
            Separator\tTab\r\nDecimal_Separator\t.\r\nMulti_Headings\tNo\r\nX_Columns\tMulti\r\n\
            Time_Pref\tRelative\r\nOperator\tsim\r\nDescription\ttwo\\\\lines\\0D\\0Ahere\r\n\
            Date\t2024/01/01\r\nTime\t12:00:00.000000\r\n***End_of_Header***\t\r\n\t\r\n\
            Channels\t2\t\t\t\r\nSamples\t2\t\t2\t\r\nDate\t2024/01/01\t\t2024/01/01\t\r\n\
            Time\t12:00:00.000000\t\t12:00:00.000000\t\r\nY_Unit_Label\tVolts\t\tVolts\t\r\n\
            X_Dimension\tTime\t\tTime\t\r\n\
            X0\t0.0000000000000000E+0\t\t0.0000000000000000E+0\t\r\n\
            Delta_X\t0.001000\t\t0.001000\t\r\n***End_of_Header***\t\t\t\t\r\n\
            X_Value\t12\tX_Value\t13\tComment\r\n\
            0.000000\t-0.002441\t0.000000\tNaN\thi\r\n\
            0.001000\t0.023437\t0.001000\t1.000000E-5\r\n\r\n";
        assert_eq!(text, want);

        // X_Columns No, comma separator: empty first cell, commas escaped in the comment.
        let opts = LvmWriteOptions {
            x_columns: XColumns::No,
            separator: Separator::Comma,
            comment: Some("a,b".into()),
            y_unit: String::new(),
            ..LvmWriteOptions::default()
        };
        let mut w = LvmWriter::new(Vec::new(), &names, 0.5, 1, &opts).expect("writer");
        w.write_row(&[1.0, -2.0]).expect("row");
        let text = String::from_utf8(w.finish().expect("finish")).expect("ASCII");
        assert!(
            text.contains("\r\nChannels,2,,\r\nSamples,1,1,\r\n"),
            "{text}"
        );
        assert!(!text.contains("Y_Unit_Label"));
        assert!(text.ends_with("X_Value,12,13,Comment\r\n,1.000000,-2.000000,a\\2Cb\r\n\r\n"));

        // Decimal comma: numbers and Time.
        let opts = LvmWriteOptions {
            decimal_comma: true,
            ..LvmWriteOptions::default()
        };
        let mut w = LvmWriter::new(Vec::new(), &names, 0.25, 2, &opts).expect("writer");
        w.write_row(&[1.5, -2.0]).expect("row");
        w.write_row(&[1.5, 2e-6]).expect("row");
        let text = String::from_utf8(w.finish().expect("finish")).expect("ASCII");
        assert!(text.contains("Decimal_Separator\t,\r\n"));
        assert!(text.contains("\r\nTime\t00:00:00,000000\r\n"));
        assert!(text.contains("Delta_X\t0,250000\t0,250000\t\r\n"));
        assert!(
            text.ends_with(
                "0,000000\t1,500000\t-2,000000\r\n0,250000\t1,500000\t2,000000E-6\r\n\r\n"
            )
        );
    }

    #[test]
    fn writer_rejects_bad_input() {
        let names = vec!["a".to_string(), "b".to_string()];
        let kind = |r: Result<LvmWriter<Vec<u8>>, LvmWriteError>| r.err().map(|e| e.kind());
        let bad = Some(io::ErrorKind::InvalidInput);
        let d = LvmWriteOptions::default();
        assert_eq!(kind(LvmWriter::new(Vec::new(), &[], 0.001, 1, &d)), bad);
        assert_eq!(kind(LvmWriter::new(Vec::new(), &names, 0.0, 1, &d)), bad);
        assert_eq!(
            kind(LvmWriter::new(Vec::new(), &names, f64::NAN, 1, &d)),
            bad
        );
        let tab_name = vec!["a\tb".to_string()];
        assert_eq!(
            kind(LvmWriter::new(Vec::new(), &tab_name, 0.001, 1, &d)),
            bad
        );
        let micro = vec!["µV".to_string()];
        assert_eq!(kind(LvmWriter::new(Vec::new(), &micro, 0.001, 1, &d)), bad);
        let comma_comma = LvmWriteOptions {
            separator: Separator::Comma,
            decimal_comma: true,
            ..d.clone()
        };
        assert_eq!(
            kind(LvmWriter::new(Vec::new(), &names, 0.001, 1, &comma_comma)),
            bad
        );
        let bad_date = LvmWriteOptions {
            date: "2024-01-01".into(),
            ..d.clone()
        };
        assert_eq!(
            kind(LvmWriter::new(Vec::new(), &names, 0.001, 1, &bad_date)),
            bad
        );
        let bad_time = LvmWriteOptions {
            time: "12:00".into(),
            ..d.clone()
        };
        assert_eq!(
            kind(LvmWriter::new(Vec::new(), &names, 0.001, 1, &bad_time)),
            bad
        );

        let mut w = LvmWriter::new(Vec::new(), &names, 0.001, 2, &d).expect("writer");
        let e = w.write_row(&[1.0]).expect_err("one value for two channels");
        assert_eq!(e.kind(), io::ErrorKind::InvalidInput);
        w.write_row(&[1.0, 2.0]).expect("row");
        assert_eq!(w.rows_written(), 1);
        let e = w.finish().expect_err("fewer rows than Samples");
        assert_eq!(e.kind(), io::ErrorKind::InvalidInput);

        let mut w = LvmWriter::new(Vec::new(), &names, 0.001, 1, &d).expect("writer");
        w.write_row(&[1.0, 2.0]).expect("row");
        let e = w
            .write_row(&[1.0, 2.0])
            .expect_err("more rows than Samples");
        assert_eq!(e.kind(), io::ErrorKind::InvalidInput);
        w.finish().expect("finish");
    }
}
