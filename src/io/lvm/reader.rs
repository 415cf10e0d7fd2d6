//! The streaming LVM reader ([`LvmReader`]) and its error ([`LvmError`]): one line in memory
//! (at most [`MAX_LINE_BYTES`]), rows handed out on demand, every line classified by its first
//! cell. The file and segment headers and the column line are parsed in `header`. Units: x and
//! `Delta_X` in seconds, values in the file's Y unit, line numbers 1-based.

use std::io::{self, BufRead, Read as _};
use std::path::Path;

use super::{MAGIC, START_SPECIAL, UTF8_BOM, X_VALUE, XColumns};

/// Longest line the reader accepts (bytes, line end excluded): bounds memory on garbage input.
pub const MAX_LINE_BYTES: usize = 64 << 20;
/// How much of an offending cell an error message quotes (characters).
const QUOTE_CHARS: usize = 40;

/// A read error: names the file and, for a parse error, the line (1-based) and what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum LvmError {
    /// The file could not be opened or read.
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
    /// The text is not a well-formed LVM file; `line` is 1-based.
    #[error("{path}:{line}: {message}")]
    Parse {
        path: String,
        line: usize,
        message: String,
    },
}

/// What a line is, from its first cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum LineKind {
    /// Empty, or only separators and spaces.
    Blank,
    /// `LabVIEW Measurement`: a (repeated) file header.
    Magic,
    /// `***Start_Special***`.
    Special,
    /// `Channels` or `Notes`: a segment header begins.
    SegmentStart,
    /// `X_Value`: the column line.
    ColumnLine,
    /// Anything else: a data row once a column line is known.
    Other,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum State {
    /// Inside a segment's data rows.
    Data,
    /// After a blank line or a header: waiting for rows, a segment header or a column line.
    Between,
}

/// Streaming reader (bounded memory): reads the header(s), then rows on demand.
///
/// Accepts what LabVIEW writes: X_Columns No/One/Multi; several segments (Multi_Headings Yes
/// with a segment header each, Multi_Headings No where later rows just continue, repeated file
/// headers); the Comment column (ignored); Tab or Comma separators (from the `Separator` tag,
/// default tab); `Decimal_Separator` `.` or `,`; CR LF or LF; empty cells = missing samples
/// (NaN); a missing `X_Columns` tag = One; `***Start_Special***`…`***End_Special***` skipped.
/// Segments after the first must repeat the first one's channel names in order, and `Delta_X`
/// must agree across channels and segments.
pub struct LvmReader<R: BufRead> {
    pub(super) reader: R,
    pub(super) path: String,
    pub(super) line_no: usize,
    /// The current line, line end removed.
    pub(super) buf: Vec<u8>,
    /// Cell text with `,` turned into `.`, for decimal-comma files.
    pub(super) scratch: Vec<u8>,
    pub(super) sep: u8,
    pub(super) point: u8,
    pub(super) x_columns: XColumns,
    pub(super) channels: Vec<String>,
    pub(super) delta_x: Option<f64>,
    /// Line of the first `Delta_X`, for messages.
    pub(super) delta_x_line: usize,
    pub(super) segments: usize,
    /// X layout of the current column line.
    pub(super) layout: XColumns,
    /// Cells of the current column line, Comment included.
    pub(super) width: usize,
    pub(super) has_comment: bool,
    pub(super) column_line: usize,
    pub(super) state: State,
    /// `buf` holds a data row not yet handed out.
    pub(super) pending: bool,
    pub(super) at_eof: bool,
    /// `buf` is the file's last line and has no line end: the file was cut there.
    pub(super) unterminated: bool,
}

impl LvmReader<io::BufReader<std::fs::File>> {
    /// Open `path` and read up to its first data row.
    pub fn open(path: &Path) -> Result<Self, LvmError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|error| LvmError::Io {
            path: name.clone(),
            error,
        })?;
        LvmReader::new(io::BufReader::with_capacity(1 << 16, file), &name)
    }
}

impl<R: BufRead> LvmReader<R> {
    /// Read the file header, the first segment header and column line, up to the first data row.
    pub fn new(reader: R, path_for_messages: &str) -> Result<Self, LvmError> {
        let mut r = LvmReader {
            reader,
            path: path_for_messages.to_string(),
            line_no: 0,
            buf: Vec::with_capacity(4096),
            scratch: Vec::with_capacity(32),
            sep: b'\t',
            point: b'.',
            x_columns: XColumns::One,
            channels: Vec::new(),
            delta_x: None,
            delta_x_line: 0,
            segments: 0,
            layout: XColumns::One,
            width: 0,
            has_comment: false,
            column_line: 0,
            state: State::Between,
            pending: false,
            at_eof: false,
            unterminated: false,
        };
        if !r.read_line()? {
            return Err(r.error_at(
                1,
                "empty file: expected \"LabVIEW Measurement\" on line 1".into(),
            ));
        }
        if !r.buf.starts_with(MAGIC) {
            return Err(r.error(format!(
                "not an LVM file: line 1 does not start with \"LabVIEW Measurement\" (found {})",
                quote(&r.buf)
            )));
        }
        r.read_file_header()?;
        if !r.advance()? {
            let message = if r.segments == 0 {
                "no column line (X_Value …): the file ends after its header".to_string()
            } else {
                format!(
                    "no data rows: the file ends after the column line on line {}",
                    r.column_line
                )
            };
            return Err(r.error_at(r.line_no.max(1), message));
        }
        r.pending = true;
        Ok(r)
    }

    /// Channel names, in file order.
    pub fn channels(&self) -> &[String] {
        &self.channels
    }

    /// Seconds per sample, from `Delta_X` of the first channel (1.0 if absent).
    pub fn delta_x(&self) -> f64 {
        self.delta_x.unwrap_or(1.0)
    }

    /// Segments (column lines) met so far.
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// Next row of values (one per channel, NaN for an empty or missing cell); Ok(false) at end
    /// of file.
    pub fn next_row(&mut self, row: &mut Vec<f64>) -> Result<bool, LvmError> {
        if !self.pending && !self.advance()? {
            return Ok(false);
        }
        self.pending = false;
        self.parse_row(row)?;
        Ok(true)
    }

    /// Number of the line read last (1-based; the current row's line after `next_row`).
    pub fn line(&self) -> usize {
        self.line_no
    }

    pub(super) fn error_at(&self, line: usize, message: String) -> LvmError {
        LvmError::Parse {
            path: self.path.clone(),
            line,
            message,
        }
    }

    pub(super) fn error(&self, message: String) -> LvmError {
        self.error_at(self.line_no, message)
    }

    /// Read the next line into `buf` without its line end; Ok(false) at end of file.
    pub(super) fn read_line(&mut self) -> Result<bool, LvmError> {
        self.buf.clear();
        if self.at_eof {
            return Ok(false);
        }
        let limit = MAX_LINE_BYTES as u64 + 1;
        let n = (&mut self.reader)
            .take(limit)
            .read_until(b'\n', &mut self.buf)
            .map_err(|error| LvmError::Io {
                path: self.path.clone(),
                error,
            })?;
        if n == 0 {
            self.at_eof = true;
            return Ok(false);
        }
        self.line_no += 1;
        self.unterminated = self.buf.last() != Some(&b'\n');
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
        } else if self.buf.len() > MAX_LINE_BYTES {
            return Err(self.error(format!("line is longer than {} MiB", MAX_LINE_BYTES >> 20)));
        }
        if self.buf.last() == Some(&b'\r') {
            self.buf.pop();
        }
        if self.line_no == 1 && self.buf.starts_with(UTF8_BOM) {
            self.buf.drain(..UTF8_BOM.len());
        }
        Ok(true)
    }

    pub(super) fn first_cell(&self) -> &[u8] {
        let sep = self.sep;
        self.buf.split(|&b| b == sep).next().unwrap_or(&[])
    }

    pub(super) fn classify(&self) -> LineKind {
        let sep = self.sep;
        if self.buf.iter().all(|&b| b == sep || b == b' ') {
            return LineKind::Blank;
        }
        if self.buf.starts_with(MAGIC) {
            return LineKind::Magic;
        }
        match self.first_cell() {
            START_SPECIAL => LineKind::Special,
            b"Channels" | b"Notes" => LineKind::SegmentStart,
            X_VALUE => LineKind::ColumnLine,
            _ => LineKind::Other,
        }
    }

    /// Read lines until `buf` holds a data row (Ok(true)) or the file ends (Ok(false)).
    fn advance(&mut self) -> Result<bool, LvmError> {
        loop {
            if !self.read_line()? {
                return Ok(false);
            }
            match self.classify() {
                LineKind::Blank => self.state = State::Between,
                LineKind::Magic => {
                    self.read_file_header()?;
                    self.state = State::Between;
                }
                LineKind::Special => {
                    self.skip_special()?;
                    self.state = State::Between;
                }
                LineKind::SegmentStart => {
                    let declared = self.read_segment_header()?;
                    self.expect_column_line(declared)?;
                    self.state = State::Data;
                }
                LineKind::ColumnLine => {
                    self.parse_column_line(None)?;
                    self.state = State::Data;
                }
                LineKind::Other => {
                    if self.segments == 0 {
                        return Err(self.error(format!(
                            "expected a segment header (Channels …) or the column line \
                             (X_Value …), found {}",
                            quote(&self.buf)
                        )));
                    }
                    // After a blank line this is Multi_Headings No data continuing the segment.
                    self.state = State::Data;
                    return Ok(true);
                }
            }
        }
    }

    /// Parse the data row in `buf` into `row`.
    pub(super) fn parse_row(&mut self, row: &mut Vec<f64>) -> Result<(), LvmError> {
        let n = self.channels.len();
        // LabVIEW ends every row with a line end: a last row without one was cut (mid-row or
        // mid-number), and its cells are not the samples that were written.
        if self.unterminated {
            return Err(self.error(format!(
                "the file ends inside this row (no line end after {}): the file is truncated",
                quote(&self.buf)
            )));
        }
        row.clear();
        row.resize(n, f64::NAN);
        let sep = self.sep;
        let cells = self.buf.iter().filter(|&&b| b == sep).count() + 1;
        if cells > self.width {
            let message = format!(
                "the row has {cells} cells but the column line on line {} has {} ({n} channels \
                 with their X and Comment columns)",
                self.column_line, self.width
            );
            return Err(self.error(message));
        }
        let multi = self.layout == XColumns::Multi;
        let comment_cell = if self.has_comment {
            self.width - 1
        } else {
            usize::MAX
        };
        for (i, cell) in self.buf.split(|&b| b == sep).enumerate() {
            if i == comment_cell {
                break;
            }
            let channel = if multi {
                (i % 2 == 1).then_some(i / 2)
            } else {
                i.checked_sub(1)
            };
            if cell.iter().all(|&b| b == b' ') {
                continue; // a missing sample (or no x)
            }
            match parse_cell(cell, self.point, &mut self.scratch) {
                Some(v) => {
                    if let Some(slot) = channel.and_then(|k| row.get_mut(k)) {
                        *slot = v;
                    }
                }
                None => {
                    let column = channel
                        .and_then(|k| self.channels.get(k))
                        .map_or("X_Value", String::as_str);
                    return Err(self.error_at(
                        self.line_no,
                        format!("column \"{column}\": {} is not a number", quote(cell)),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// A number cell: `,` read as `.` in decimal-comma files; `NaN`, `Inf`, `-Inf` accepted.
pub(super) fn parse_cell(cell: &[u8], point: u8, scratch: &mut Vec<u8>) -> Option<f64> {
    let cell = cell.trim_ascii();
    let text = if point == b'.' {
        cell
    } else {
        scratch.clear();
        scratch.extend(cell.iter().map(|&b| if b == point { b'.' } else { b }));
        &scratch[..]
    };
    std::str::from_utf8(text).ok()?.parse::<f64>().ok()
}

/// Cell or line text for a message: quoted, lossy UTF-8, at most [`QUOTE_CHARS`] characters.
pub(super) fn quote(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let mut s: String = text.chars().take(QUOTE_CHARS).collect();
    if text.chars().count() > QUOTE_CHARS {
        s.push('…');
    }
    format!("{s:?}")
}

#[cfg(test)]
mod tests {
    //! Pins: the reader against the sample's text and against every generator variant (same
    //! values as the One/tab/dot file), LabVIEW's variations (LF, appended writes, repeated
    //! headers, holes), and bad input as errors naming the line; damaged files never panic.

    use super::*;
    use crate::io::lvm::test_support::*;
    use crate::io::lvm::{format_number, read_lvm};

    #[test]
    fn reader_on_the_sample() {
        let path = reference_dir().join(SAMPLE);
        let data = read_lvm(&path).expect("read sample");
        assert_eq!(data.channels, label_order());
        assert_eq!(data.samples(), 2000);
        assert_eq!(data.segments, 1);
        assert_eq!(data.delta_x, 0.001);
        let ch = |name: &str| data.channel(name).expect(name);
        // Line 23 (row 0): 0.000000 -0.002441 -0.004395 -0.005371 0.000000 ...
        assert_eq!(ch("12")[0], -0.002441);
        assert_eq!(ch("13")[0], -0.004395);
        assert_eq!(ch("14")[0], -0.005371);
        assert!(
            ch("15").iter().all(|&v| v == 0.0),
            "reference electrode 15 is flat"
        );
        // Last row, x = 1.999000.
        assert_eq!(ch("12")[1999], -0.011230);
        assert_eq!(ch("13")[1999], -0.004883);
        assert_eq!(ch("87")[1999], -0.005127);
        assert!(data.channel("88").is_none());
        // Every cell against an independent split of the text.
        let lines = sample_lines();
        for (i, line) in lines[23..2023].iter().enumerate() {
            let cells: Vec<&str> = line.split('\t').collect();
            assert_eq!(cells[0], format_number(i as f64 * 0.001));
            for (k, cell) in cells[1..].iter().enumerate() {
                assert_eq!(data.columns[k][i], cell.parse::<f64>().expect("number"));
            }
        }
        // Streaming: line numbers follow the rows.
        let mut r = LvmReader::open(&path).expect("open");
        assert_eq!(r.line(), 24);
        let mut row = Vec::new();
        assert!(r.next_row(&mut row).expect("row"));
        assert_eq!(r.line(), 24);
        assert_eq!(row.len(), 60);
        assert!(r.next_row(&mut row).expect("row"));
        assert_eq!(r.line(), 25);
    }

    #[test]
    fn reader_on_generator_variants() {
        let dir = tempfile::tempdir().expect("temp dir");
        let base = read_lvm(&generate(dir.path(), "one.lvm", &[])).expect("One");
        assert_eq!(
            base,
            read_lvm(&reference_dir().join(SAMPLE)).expect("sample")
        );
        let variants: &[(&str, &[&str])] = &[
            ("no.lvm", &["--xcols", "No"]),
            ("multi.lvm", &["--xcols", "Multi"]),
            ("comma_decimal.lvm", &["--decimal", ","]),
            ("comma_sep.lvm", &["--sep", "comma"]),
            ("comment.lvm", &["--comment", "culture day 14"]),
            (
                "multi_all.lvm",
                &["--xcols", "Multi", "--decimal", ",", "--comment", "x"],
            ),
            (
                "no_comma.lvm",
                &["--xcols", "No", "--sep", "comma", "--comment", "y"],
            ),
        ];
        for (name, args) in variants {
            let data = read_lvm(&generate(dir.path(), name, args))
                .unwrap_or_else(|e| panic!("{args:?}: {e}"));
            assert_eq!(data, base, "{args:?}");
        }
        // Two segments (Multi_Headings Yes): segment 2 is seed 2's recording.
        let two = read_lvm(&generate(dir.path(), "two.lvm", &["--segments", "2"])).expect("2");
        let seed2 = read_lvm(&generate(dir.path(), "seed2.lvm", &["--seed", "2"])).expect("s2");
        assert_eq!(two.segments, 2);
        assert_eq!(two.samples(), 4000);
        assert_eq!(two.channels, base.channels);
        for k in 0..60 {
            assert_eq!(two.columns[k][..2000], base.columns[k][..]);
            assert_eq!(two.columns[k][2000..], seed2.columns[k][..]);
        }
        // Readers follow Delta_X even where it is rounded (1/2048 s → 0.000488).
        let odd = read_lvm(&generate(
            dir.path(),
            "2048.lvm",
            &["--rate", "2048", "--seconds", "1"],
        ))
        .expect("2048 Hz");
        assert_eq!(odd.delta_x, 0.000488);
        assert_eq!(odd.samples(), 2048);
    }

    #[test]
    fn reader_accepts_labview_variations() {
        let lines = sample_lines();
        let base = parse_bytes(&sample_bytes()).expect("sample");

        // LF line ends.
        let lf = lines.join("\n").into_bytes();
        assert_eq!(parse_bytes(&lf).expect("LF"), base);

        // No X_Columns tag = One.
        let mut no_tag = lines.clone();
        no_tag.retain(|l| !l.starts_with("X_Columns"));
        assert_eq!(
            parse_bytes(&join_crlf(&no_tag)).expect("no X_Columns"),
            base
        );

        // Multi_Headings No: a later write appends rows (first one with a comment), no blank line.
        let mut appended = lines[..2023].to_vec();
        let mut extra = lines[23..2023].to_vec();
        extra[0].push_str("\tsecond write");
        appended.extend(extra);
        appended.push(String::new());
        appended.push(String::new());
        let data = parse_bytes(&join_crlf(&appended)).expect("appended");
        assert_eq!(data.samples(), 4000);
        assert_eq!(data.segments, 1);
        assert_eq!(data.columns[5][2000..], base.columns[5][..]);

        // A second LabVIEW run appending: the whole file again, with a special block between.
        let mut twice = lines.clone();
        twice.pop(); // the sample ends CR LF: drop the empty tail
        twice.extend(
            [
                "***Start_Special***",
                "Binary_Data",
                "1\t2",
                "***End_Special***",
            ]
            .map(String::from),
        );
        twice.extend(lines.iter().cloned());
        let data = parse_bytes(&join_crlf(&twice)).expect("twice");
        assert_eq!(data.segments, 2);
        assert_eq!(data.samples(), 4000);
        assert_eq!(data.columns[59][2000..], base.columns[59][..]);

        // Empty cells and short rows are missing samples.
        let mut holes = lines.clone();
        let cells: Vec<&str> = holes[30].split('\t').collect();
        let mut cells: Vec<String> = cells.iter().map(|s| s.to_string()).collect();
        cells[3] = String::new();
        holes[30] = cells.join("\t");
        holes[31] = holes[31]
            .split('\t')
            .take(10)
            .collect::<Vec<_>>()
            .join("\t");
        let data = parse_bytes(&join_crlf(&holes)).expect("holes");
        assert!(data.columns[2][7].is_nan());
        assert_eq!(data.columns[1][7], base.columns[1][7]);
        assert_eq!(data.columns[8][8], base.columns[8][8]);
        assert!(data.columns[9][8].is_nan() && data.columns[59][8].is_nan());
    }

    // ------------------------------------------------------------------ bad input

    #[test]
    fn bad_files_are_errors_naming_the_line() {
        let lines = sample_lines();

        let (line, message) = parse_err(b"");
        assert_eq!(line, 1);
        assert!(message.contains("empty file"), "{message}");

        let mut rng = XorShift(7);
        let garbage: Vec<u8> = (0..5000).map(|_| rng.next() as u8).collect();
        let (line, message) = parse_err(&garbage);
        assert_eq!(line, 1);
        assert!(message.contains("not an LVM file"), "{message}");

        let mut wrong = lines.clone();
        wrong[0] = "LabVIEW Measurment\t".into();
        let (line, message) = parse_err(&join_crlf(&wrong));
        assert_eq!(line, 1);
        assert!(message.contains("LabVIEW Measurement"), "{message}");

        // Truncated: file header only; no end of the file header; mid segment header; after
        // the segment header; after the column line.
        let (line, message) = parse_err(&join_crlf(&lines[..13]));
        assert!(message.contains("no column line"), "{message}");
        assert_eq!(line, 13);
        let (line, message) = parse_err(&join_crlf(&lines[..8]));
        assert!(message.contains("missing ***End_of_Header***"), "{message}");
        assert_eq!(line, 8);
        let (line, message) = parse_err(&join_crlf(&lines[..18]));
        assert!(message.contains("missing ***End_of_Header***"), "{message}");
        assert!(message.contains("line 14"), "{message}");
        assert_eq!(line, 18);
        let (line, message) = parse_err(&join_crlf(&lines[..22]));
        assert!(message.contains("no column line"), "{message}");
        assert_eq!(line, 22);
        let (line, message) = parse_err(&join_crlf(&lines[..23]));
        assert!(message.contains("no data rows"), "{message}");
        assert_eq!(line, 23);

        // A row with more cells than the column line allows (line 30).
        let mut more = lines.clone();
        more[29].push_str("\tcomment\textra");
        let (line, message) = parse_err(&join_crlf(&more));
        assert_eq!(line, 30);
        assert!(message.contains("63 cells"), "{message}");

        // A non-numeric cell on line 40, channel 5 = electrode "16".
        let mut text = lines.clone();
        let mut cells: Vec<String> = text[39].split('\t').map(str::to_string).collect();
        cells[5] = "0.00x1".into();
        text[39] = cells.join("\t");
        let (line, message) = parse_err(&join_crlf(&text));
        assert_eq!(line, 40);
        assert!(
            message.contains("\"16\"") && message.contains("0.00x1"),
            "{message}"
        );

        // A non-numeric x cell.
        let mut text = lines.clone();
        text[99] = text[99].replacen("0.", "O.", 1);
        let (line, message) = parse_err(&join_crlf(&text));
        assert_eq!(line, 100);
        assert!(message.contains("X_Value"), "{message}");

        // Inconsistent Delta_X within a segment (line 21) and across segments.
        let mut dx = lines.clone();
        dx[20] = dx[20].replacen("0.001000\t", "0.002000\t", 1);
        let (line, message) = parse_err(&join_crlf(&dx));
        assert_eq!(line, 21);
        assert!(message.contains("inconsistent Delta_X"), "{message}");
        let mut second = lines.clone();
        second.pop();
        let mut other = lines.clone();
        other[20] = other[20].replace("0.001000", "0.002000");
        second.extend(other);
        let (line, message) = parse_err(&join_crlf(&second));
        assert_eq!(line, 2025 + 20);
        assert!(message.contains("inconsistent Delta_X"), "{message}");

        // A later segment with other channels (its column line is line 2025 + 22).
        let mut second = lines.clone();
        second.pop();
        let mut other = lines.clone();
        other[22] = other[22].replace("\t13\t", "\t31\t");
        second.extend(other);
        let (line, message) = parse_err(&join_crlf(&second));
        assert_eq!(line, 2025 + 22);
        assert!(
            message.contains("\"31\"") && message.contains("\"13\""),
            "{message}"
        );

        // Channels disagreeing with the column line.
        let mut count = lines.clone();
        count[13] = count[13].replacen("60", "59", 1);
        let (line, message) = parse_err(&join_crlf(&count));
        assert_eq!(line, 23);
        assert!(message.contains("Channels on line 14"), "{message}");

        // Unknown X_Columns value; data before any column line.
        let mut xc = lines.clone();
        xc[6] = "X_Columns\tTwo".into();
        let (line, _) = parse_err(&join_crlf(&xc));
        assert_eq!(line, 7);
        let mut early = lines[..13].to_vec();
        early.push("0.000000\t1.0".into());
        let (line, message) = parse_err(&join_crlf(&early));
        assert_eq!(line, 14);
        assert!(message.contains("expected a segment header"), "{message}");
    }

    #[test]
    fn damaged_files_never_panic() {
        let bytes = sample_bytes();
        let mut rng = XorShift(0xD1B5_4A32_D192_ED03);
        let mut outcomes = [0usize; 2];
        for _ in 0..200 {
            let cut = (rng.next() % bytes.len() as u64) as usize;
            outcomes[usize::from(parse_bytes(&bytes[..cut]).is_ok())] += 1;
        }
        for _ in 0..200 {
            let mut damaged = bytes.clone();
            let at = (rng.next() % bytes.len() as u64) as usize;
            damaged[at] ^= (rng.next() % 255 + 1) as u8;
            outcomes[usize::from(parse_bytes(&damaged).is_ok())] += 1;
        }
        // Headers are a small part of the file, so most damage lands in rows; both outcomes occur.
        assert!(outcomes[0] > 0 && outcomes[1] > 0, "{outcomes:?}");
        // Damage concentrated in the header, where every branch of the parser lives.
        let head = &bytes[..16_384];
        for at in 0..3000 {
            let mut damaged = head.to_vec();
            damaged[at] ^= (rng.next() % 255 + 1) as u8;
            let _ = parse_bytes(&damaged);
            let _ = parse_bytes(&bytes[..at]);
        }
    }
}
