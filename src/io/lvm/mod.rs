//! LabVIEW Measurement (.lvm) text files: a streaming writer and a streaming reader.
//!
//! The layout is the one LabVIEW's "Write To Measurement File" (writer version 2) puts on disk,
//! as pinned in `shared/reference/lvm_format.md` §1: CR LF line ends, tab (or comma) between
//! cells, a two-cell-per-line file header closed by `***End_of_Header***` and a separator-only
//! line, a segment header whose lines are padded to the column-line width (§1.5), the column line
//! `X_Value … Comment`, then one row per sample and a blank line after the rows (§1.6). Numbers
//! are written as LabVIEW writes them (§1.7, [`format_number`]): 6 decimals in fixed notation,
//! a 6-decimal mantissa with a signed exponent outside 1e-4 ≤ |x| < 1e7, exact binary ties in
//! fixed notation rounded toward zero. Units: x and `Delta_X` in seconds; values in the file's Y
//! unit (`Volts` by default — store DAQ-input volts, since fixed notation resolves only 1e-6 of
//! the unit). Text is ASCII only (§1.8): LabVIEW reads cp1252, so the writer refuses anything
//! else rather than garble it.
//!
//! Both directions stream with bounded memory: [`LvmWriter`] formats one row at a time into a
//! reused buffer, [`LvmReader`] holds one line (at most [`MAX_LINE_BYTES`]) and hands out rows on
//! demand. The reader accepts what LabVIEW writes (X_Columns No/One/Multi, several segments,
//! repeated file headers, `***Start_Special***` blocks, comma or tab, decimal comma, LF or CR LF)
//! and turns anything else into an [`LvmError`] naming the line; it never panics on input.

use std::fmt::Write as _;
use std::io::{self, BufRead, BufWriter, Read as _, Write};
use std::path::Path;

/// Row 0, cell 0 of every LVM file.
const MAGIC: &[u8] = b"LabVIEW Measurement";
const END_OF_HEADER: &[u8] = b"***End_of_Header***";
const START_SPECIAL: &[u8] = b"***Start_Special***";
const END_SPECIAL: &[u8] = b"***End_Special***";
const X_VALUE: &[u8] = b"X_Value";
const COMMENT: &[u8] = b"Comment";
const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// Longest line the reader accepts (bytes, line end excluded): bounds memory on garbage input.
pub const MAX_LINE_BYTES: usize = 64 << 20;
/// Longest file header the reader accepts (lines); LabVIEW writes about a dozen.
const MAX_FILE_HEADER_LINES: usize = 1000;
/// How much of an offending cell an error message quotes (characters).
const QUOTE_CHARS: usize = 40;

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

/// X column layout (§1.4).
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

    /// Column-line width W for `n` channels, the Comment column included (§1.5).
    fn width(self, n: usize) -> usize {
        match self {
            XColumns::No | XColumns::One => n + 2,
            XColumns::Multi => 2 * n + 1,
        }
    }
}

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
    /// `Description` header line (after `Operator`), escaped like a comment (§1.4).
    pub description: Option<String>,
    /// Written, escaped, in the first data row's Comment cell.
    pub comment: Option<String>,
    /// `Y_Unit_Label` of every channel; default "Volts". Empty: the line is left out, as
    /// LabVIEW 2026 does for channels without a unit (§1.3).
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

// ------------------------------------------------------------------------------- number text

/// Format a number as LabVIEW writes it (§1.7).
///
/// x = 0 or -4 ≤ floor(log10|x|) ≤ 6 → fixed with 6 decimals, exact binary ties rounded toward
/// zero (0.0234375 → "0.023437"); otherwise a mantissa with 6 decimals, `E`, explicit sign and
/// unpadded exponent ("1.953125E-5", "1.000000E+7"), ties there rounded half away from zero as
/// the reference generator does (LabVIEW's behaviour is unconfirmed, §1.7). NaN → "NaN",
/// ±inf → "Inf"/"-Inf", -0.0 → "-0.000000". The fixed/exponent choice uses the exact value of
/// the f64, not a rounded logarithm. The decimal comma is applied by the writer.
pub fn format_number(x: f64) -> String {
    let mut bytes = Vec::with_capacity(16);
    push_number(&mut bytes, x, b'.');
    bytes.into_iter().map(char::from).collect()
}

/// Smallest |x| written in fixed notation. The f64 nearest 1e-4 lies just above 10^-4 and its
/// predecessor below, so `|x| >= FIXED_MIN` is exactly floor(log10|x|) >= -4.
const FIXED_MIN: f64 = 1e-4;
/// Fixed notation up to (excluding) this |x|; 1e7 is exact in binary.
const FIXED_END: f64 = 1e7;

/// Append the §1.7 text of `x` with `point` as the decimal separator.
fn push_number(out: &mut Vec<u8>, x: f64, point: u8) {
    if x.is_nan() {
        out.extend_from_slice(b"NaN");
        return;
    }
    if x.is_infinite() {
        out.extend_from_slice(if x > 0.0 { b"Inf" } else { b"-Inf" });
        return;
    }
    if x.is_sign_negative() {
        out.push(b'-');
    }
    let a = x.abs();
    if a == 0.0 || (FIXED_MIN..FIXED_END).contains(&a) {
        push_fixed(out, a, point);
    } else {
        push_exponent(out, a, point);
    }
}

/// The value a number reads back as from its §1.7 text (what [`format_number`] writes, parsed):
/// without formatting in the fixed range, where the text is N millionths and the nearest f64
/// to N·10⁻⁶ is N / 10⁶ in IEEE division (N < 2⁵³ and 10⁶ are exact).
pub fn recorded_value(x: f64) -> f64 {
    let a = x.abs();
    if a == 0.0 || (FIXED_MIN..FIXED_END).contains(&a) {
        let v = micro_units(a) as f64 / 1e6;
        if x.is_sign_negative() { -v } else { v }
    } else {
        format_number(x).parse().unwrap_or(x)
    }
}

/// |x| < 1e7 with 6 decimals, exact ties toward zero: the f64 is m·2^e exactly, so
/// round(m·10^6 / 2^-e) is done in integers (m·10^6 < 2^73 fits a u128).
fn push_fixed(out: &mut Vec<u8>, a: f64, point: u8) {
    let micro = micro_units(a);
    push_u64(out, micro / 1_000_000);
    out.push(point);
    push_padded(out, micro % 1_000_000, 6);
}

/// round(|a| · 10⁶), ties toward zero, exactly (for |a| < 1e7).
fn micro_units(a: f64) -> u64 {
    let bits = a.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    let (mantissa, exp) = if biased == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), biased - 1075)
    };
    let scaled = u128::from(mantissa) * 1_000_000;
    let micro: u128 = if exp >= 0 {
        // Not reached for |x| < 1e7 (a normal f64 with exp >= 0 is >= 2^52), kept total.
        scaled.checked_shl(exp.unsigned_abs()).unwrap_or(u128::MAX)
    } else {
        let shift = exp.unsigned_abs();
        if shift >= 127 {
            0 // below 2^-54: rounds to 0 whatever the mantissa (only 0.0 gets here)
        } else {
            let q = scaled >> shift;
            let r = scaled - (q << shift);
            let half = 1u128 << (shift - 1);
            q + u128::from(r > half)
        }
    };
    u64::try_from(micro).unwrap_or(u64::MAX)
}

/// Collects, from Rust's exact `{:e}` text, the first 8 significant digits and the exponent.
#[derive(Default)]
struct LeadingDigits {
    digits: [u8; 8],
    count: usize,
    in_exponent: bool,
    exponent_negative: bool,
    exponent: i32,
}

impl std::fmt::Write for LeadingDigits {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        for b in s.bytes() {
            match b {
                b'e' | b'E' => self.in_exponent = true,
                b'-' if self.in_exponent => self.exponent_negative = true,
                b'0'..=b'9' if self.in_exponent => {
                    self.exponent = self.exponent.saturating_mul(10) + i32::from(b - b'0');
                }
                b'0'..=b'9' => {
                    if let Some(slot) = self.digits.get_mut(self.count) {
                        *slot = b - b'0';
                        self.count += 1;
                    }
                }
                _ => {}
            }
        }
        Ok(())
    }
}

/// `d.ddddddE±e` for |x| outside the fixed range, ties half away from zero.
fn push_exponent(out: &mut Vec<u8>, a: f64, point: u8) {
    // 800 digits exceed the longest exact decimal expansion of an f64 (767 significant digits),
    // so Rust prints the value exactly and the 8th digit is a true truncation: rounding half away
    // from zero then needs only that digit.
    let mut lead = LeadingDigits::default();
    // LeadingDigits::write_str never fails, so neither does write!.
    let _ = write!(lead, "{a:.800e}");
    let mut mantissa = lead.digits[..7]
        .iter()
        .fold(0u32, |m, &d| m * 10 + u32::from(d));
    let mut exponent = if lead.exponent_negative {
        -lead.exponent
    } else {
        lead.exponent
    };
    if lead.digits[7] >= 5 {
        mantissa += 1;
        if mantissa == 10_000_000 {
            mantissa = 1_000_000;
            exponent += 1;
        }
    }
    push_u64(out, u64::from(mantissa / 1_000_000));
    out.push(point);
    push_padded(out, u64::from(mantissa % 1_000_000), 6);
    out.push(b'E');
    out.push(if exponent < 0 { b'-' } else { b'+' });
    push_u64(out, u64::from(exponent.unsigned_abs()));
}

/// X0 cells: 16 decimals in exponent notation, explicit sign, e.g. `0.0000000000000000E+0`.
fn format_x0(x: f64, point: u8) -> Vec<u8> {
    let text = format!("{x:.16E}");
    let text = match text.split_once('E') {
        Some((m, e)) if !e.starts_with('-') => format!("{m}E+{e}"),
        _ => text,
    };
    text.bytes()
        .map(|b| if b == b'.' { point } else { b })
        .collect()
}

fn push_u64(out: &mut Vec<u8>, mut v: u64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    out.extend_from_slice(&tmp[i..]);
}

fn push_padded(out: &mut Vec<u8>, v: u64, width: usize) {
    let start = out.len();
    push_u64(out, v);
    let len = out.len() - start;
    if len < width {
        let pad = width - len;
        out.splice(start..start, std::iter::repeat_n(b'0', pad));
    }
}

// ------------------------------------------------------------------------------------ writer

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

/// A header or column-line cell: ASCII, no control characters, no separator.
fn check_cell(what: &str, text: &str, sep: u8) -> io::Result<()> {
    if !text.is_ascii() {
        return Err(invalid(format!(
            "LVM {what} {text:?} is not ASCII (LabVIEW reads cp1252; lvm_format.md §1.8)"
        )));
    }
    if let Some(b) = text.bytes().find(|&b| b < 0x20 || b == 0x7f || b == sep) {
        return Err(invalid(format!(
            "LVM {what} {text:?} contains byte 0x{b:02X} (a control character or the separator)"
        )));
    }
    Ok(())
}

/// Comment/Description escaping (§1.4): `\` → `\\`, control characters → `\XX` hex. The
/// separator is escaped too (`\2C` for a comma), so the row keeps its cell count; LabVIEW's
/// handling of a comma in a comma-separated comment is not known.
fn escape_text(what: &str, text: &str, sep: u8) -> io::Result<Vec<u8>> {
    if !text.is_ascii() {
        return Err(invalid(format!(
            "LVM {what} {text:?} is not ASCII (LabVIEW reads cp1252; lvm_format.md §1.8)"
        )));
    }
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

fn check_date(date: &str) -> io::Result<()> {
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
        Err(invalid(format!("LVM date {date:?} is not YYYY/MM/DD")))
    }
}

fn check_time(time: &str) -> io::Result<()> {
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
        Err(invalid(format!("LVM time {time:?} is not HH:MM:SS.ffffff")))
    }
}

/// Streaming writer: header written by [`LvmWriter::new`], then one row per sample, bounded
/// memory.
///
/// One segment (`Multi_Headings No`), `Samples` = the `samples` given up front, X0 = 0,
/// `Delta_X` = `delta_x_s`. The x of row i is i·`delta_x_s`. Lines end CR LF; cell counts follow
/// §1.5 and the skeleton §1.9; [`LvmWriter::finish`] writes the blank line after the rows.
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
    /// Errors (`InvalidInput`): no channels; a channel name, operator or unit that is empty
    /// (names only), not ASCII, or holds a control character or the separator; `delta_x_s` not
    /// finite and positive; date or time malformed; decimal comma with a comma separator.
    pub fn new(
        w: W,
        channels: &[String],
        delta_x_s: f64,
        samples: u64,
        opts: &LvmWriteOptions,
    ) -> io::Result<Self> {
        let sep = opts.separator.byte();
        let point = if opts.decimal_comma { b',' } else { b'.' };
        if sep == point {
            return Err(invalid(
                "LVM: a decimal comma needs the tab separator (lvm_format.md §1.7)".into(),
            ));
        }
        if channels.is_empty() {
            return Err(invalid("LVM: at least one channel is needed".into()));
        }
        for name in channels {
            if name.is_empty() {
                return Err(invalid("LVM channel name is empty".into()));
            }
            check_cell("channel name", name, sep)?;
        }
        if !(delta_x_s.is_finite() && delta_x_s > 0.0) {
            return Err(invalid(format!(
                "LVM Delta_X must be finite and positive, not {delta_x_s}"
            )));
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
        // The file header: exactly two cells per line (§1.5, lvm_read pitfall 2).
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
    /// Errors (`InvalidInput`): the wrong number of values, or more rows than `samples`.
    pub fn write_row(&mut self, values: &[f64]) -> io::Result<()> {
        if values.len() != self.channels {
            return Err(invalid(format!(
                "LVM row {}: {} values for {} channels",
                self.rows,
                values.len(),
                self.channels
            )));
        }
        if self.rows >= self.samples {
            return Err(invalid(format!(
                "LVM row {}: the header promised Samples {}",
                self.rows, self.samples
            )));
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
    /// Fewer rows than `samples` is an `InvalidInput` error, returned after the file has been
    /// completed and flushed (its `Samples` then overstates the rows).
    pub fn finish(mut self) -> io::Result<W> {
        self.out.write_all(b"\r\n")?;
        self.out.flush()?;
        let (rows, samples) = (self.rows, self.samples);
        let w = self.out.into_inner().map_err(|e| e.into_error())?;
        if rows < samples {
            return Err(invalid(format!(
                "LVM: {rows} rows written but the header says Samples {samples}"
            )));
        }
        Ok(w)
    }
}

// ------------------------------------------------------------------------------------ reader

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
enum LineKind {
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
enum State {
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
    reader: R,
    path: String,
    line_no: usize,
    /// The current line, line end removed.
    buf: Vec<u8>,
    /// Cell text with `,` turned into `.`, for decimal-comma files.
    scratch: Vec<u8>,
    sep: u8,
    point: u8,
    x_columns: XColumns,
    channels: Vec<String>,
    delta_x: Option<f64>,
    /// Line of the first `Delta_X`, for messages.
    delta_x_line: usize,
    segments: usize,
    /// X layout of the current column line.
    layout: XColumns,
    /// Cells of the current column line, Comment included.
    width: usize,
    has_comment: bool,
    column_line: usize,
    state: State,
    /// `buf` holds a data row not yet handed out.
    pending: bool,
    at_eof: bool,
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

    // ------------------------------------------------------------------ internals

    fn error_at(&self, line: usize, message: String) -> LvmError {
        LvmError::Parse {
            path: self.path.clone(),
            line,
            message,
        }
    }

    fn error(&self, message: String) -> LvmError {
        self.error_at(self.line_no, message)
    }

    /// Read the next line into `buf` without its line end; Ok(false) at end of file.
    fn read_line(&mut self) -> Result<bool, LvmError> {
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

    fn first_cell(&self) -> &[u8] {
        let sep = self.sep;
        self.buf.split(|&b| b == sep).next().unwrap_or(&[])
    }

    fn classify(&self) -> LineKind {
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

    /// `buf` holds the `LabVIEW Measurement` line; read up to `***End_of_Header***`.
    fn read_file_header(&mut self) -> Result<(), LvmError> {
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

    fn skip_special(&mut self) -> Result<(), LvmError> {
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
    fn read_segment_header(&mut self) -> Result<Option<(usize, usize)>, LvmError> {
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
    fn expect_column_line(&mut self, declared: Option<(usize, usize)>) -> Result<(), LvmError> {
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
    fn parse_column_line(&mut self, declared: Option<(usize, usize)>) -> Result<(), LvmError> {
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

    /// Parse the data row in `buf` into `row`.
    fn parse_row(&mut self, row: &mut Vec<f64>) -> Result<(), LvmError> {
        let n = self.channels.len();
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
fn parse_cell(cell: &[u8], point: u8, scratch: &mut Vec<u8>) -> Option<f64> {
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
fn quote(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let mut s: String = text.chars().take(QUOTE_CHARS).collect();
    if text.chars().count() > QUOTE_CHARS {
        s.push('…');
    }
    format!("{s:?}")
}

// ---------------------------------------------------------------------------- whole file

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

fn collect<R: BufRead>(mut reader: LvmReader<R>) -> Result<LvmData, LvmError> {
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

#[cfg(test)]
mod tests {
    //! Pins: number text against every §1.7 example and, value for value, against the reference
    //! generator's `lv_number`; the writer against the sample file byte for byte; the reader
    //! against the sample's text and against every generator variant (same values as the
    //! One/tab/dot file); round trips within 5e-7; and bad input as errors naming the line.

    use super::*;
    use std::path::PathBuf;
    use std::process::Command;

    #[test]
    fn recorded_value_equals_the_text_read_back() {
        // Every range and the ties: random magnitudes, exact half-millionths, tiny and huge.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut values = vec![
            0.0,
            -0.0,
            1e-4,
            -1e-4,
            9.999_999_5e6,
            1e7,
            5e-7,
            2.5e-6,
            -0.2600005,
        ];
        for _ in 0..200_000 {
            let r = next();
            let mag = 10f64.powi((r % 16) as i32 - 8);
            let frac = (next() >> 11) as f64 / (1u64 << 53) as f64;
            let sign = if r & (1 << 40) != 0 { -1.0 } else { 1.0 };
            values.push(sign * mag * frac);
            // Exact ties: (2k + 1) / 2 millionths.
            values.push(sign * ((next() % 2_000_000) as f64 * 2.0 + 1.0) / 2e6);
        }
        for v in values {
            let want: f64 = format_number(v).parse().unwrap();
            let got = recorded_value(v);
            assert!(
                got.to_bits() == want.to_bits() || (got == 0.0 && want == 0.0),
                "{v:e}: {got:e} vs {want:e} ({})",
                format_number(v)
            );
        }
    }

    const SAMPLE: &str = "lvm/mea60_1kHz_2s.lvm";
    const GENERATOR: &str = "lvm/make_mea_lvm.py";

    /// `shared/reference`, beside or inside the crate (`CULTURESIM_REFERENCE` overrides).
    fn reference_dir() -> PathBuf {
        let base = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut candidates = Vec::new();
        if let Some(dir) = std::env::var_os("CULTURESIM_REFERENCE") {
            candidates.push(PathBuf::from(dir));
        }
        // The sample and its generator are copied into the repository (tests/fixtures/lvm, from
        // shared/reference/lvm) so the tests run on a bare clone.
        candidates.push(base.join("tests/fixtures"));
        candidates.push(base.join("shared/reference"));
        candidates.push(base.join("../shared/reference"));
        for c in &candidates {
            if c.join(SAMPLE).is_file() {
                return c.clone();
            }
        }
        panic!(
            "the LVM reference files are missing: looked for {SAMPLE} under {candidates:?} \
             (set CULTURESIM_REFERENCE to the shared/reference folder)"
        );
    }

    fn sample_bytes() -> Vec<u8> {
        std::fs::read(reference_dir().join(SAMPLE)).expect("read the sample LVM file")
    }

    /// Run make_mea_lvm.py into `dir`; python3 must exist (the test fails, loudly, without it).
    fn generate(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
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

    fn parse_bytes(bytes: &[u8]) -> Result<LvmData, LvmError> {
        collect(LvmReader::new(bytes, "<bytes>")?)
    }

    fn parse_err(bytes: &[u8]) -> (usize, String) {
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
    fn sample_lines() -> Vec<String> {
        let text = String::from_utf8(sample_bytes()).expect("sample is ASCII");
        text.split("\r\n").map(str::to_string).collect()
    }

    fn join_crlf(lines: &[String]) -> Vec<u8> {
        lines.join("\r\n").into_bytes()
    }

    struct XorShift(u64);
    impl XorShift {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        /// Uniform in [-1, 1).
        fn signed_unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    fn label_order() -> Vec<String> {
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

    // ------------------------------------------------------------------ number text

    #[test]
    fn format_number_examples_of_section_1_7() {
        let cases: &[(f64, &str)] = &[
            (0.001, "0.001000"),
            (-0.014640, "-0.014640"),
            (0.0, "0.000000"),
            (-0.0, "-0.000000"),
            (0.0234375, "0.023437"),
            (-0.0234375, "-0.023437"),
            (1.953125e-5, "1.953125E-5"),
            (2e-6, "2.000000E-6"),
            (1e7, "1.000000E+7"),
            (1.0 / 2048.0, "0.000488"),
            (1.0 / 30000.0, "3.333333E-5"),
            (1.0 / 1000.0, "0.001000"),
            (1.0 / 10000.0, "0.000100"),
            (1.0 / 20000.0, "5.000000E-5"),
            (1.0 / 25000.0, "4.000000E-5"),
            (1.0 / 40000.0, "2.500000E-5"),
            (1.0 / 50000.0, "2.000000E-5"),
            (-0.002441, "-0.002441"),
            (1.999, "1.999000"),
            (9999999.0, "9999999.000000"),
            (123.456789, "123.456789"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "Inf"),
            (f64::NEG_INFINITY, "-Inf"),
            // Exact exponent-form tie, half away from zero like the generator (ties-to-even
            // would give 1.234566E+7).
            (12345665.0, "1.234567E+7"),
            (-12345665.0, "-1.234567E+7"),
            (9.9999999e-5, "1.000000E-4"),
            (1e300, "1.000000E+300"),
            (5e-324, "4.940656E-324"),
        ];
        for &(x, want) in cases {
            assert_eq!(format_number(x), want, "format_number({x:e})");
        }
        // The boundary 1e-4 is decided on the exact value: the f64 below 1e-4 is < 10^-4.
        let below = f64::from_bits(1e-4f64.to_bits() - 1);
        assert_eq!(format_number(1e-4), "0.000100");
        assert_eq!(format_number(below), "1.000000E-4");
        assert_eq!(format_x0(0.0, b'.'), b"0.0000000000000000E+0");
        assert_eq!(format_x0(0.0, b','), b"0,0000000000000000E+0");
    }

    #[test]
    fn format_number_matches_the_reference_generator() {
        // Values of every magnitude plus many exact binary ties (k·2^-12, k·2^-20, k/2).
        let mut rng = XorShift(0x9E37_79B9_7F4A_7C15);
        let mut values: Vec<f64> = Vec::new();
        for _ in 0..6000 {
            let e = (rng.next() % 40) as i32 - 20;
            values.push(rng.signed_unit() * 10f64.powi(e));
        }
        for _ in 0..3000 {
            let k = (rng.next() % 8192) as f64 - 4096.0;
            values.push(k / 4096.0);
            values.push(k / 1_048_576.0);
            values.push((rng.next() % 40_000_000) as f64 / 2.0);
        }
        values.extend([0.0, -0.0, 1e-300, 5e-324, 1.7e308, 0.5e-6, 1.5e-5, 2.5e-7]);
        let input: String = values.iter().map(|v| format!("{v:?}\n")).collect();
        let dir = reference_dir().join("lvm");
        let program = format!(
            "import sys; sys.path.insert(0, {:?}); from make_mea_lvm import lv_number; \
             sys.stdout.write(''.join(lv_number(float(l)) + '\\n' for l in sys.stdin))",
            dir.display().to_string()
        );
        let mut child = Command::new("python3")
            .arg("-c")
            .arg(&program)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("python3 is needed for this test but failed: {e}"));
        child
            .stdin
            .take()
            .expect("stdin")
            .write_all(input.as_bytes())
            .expect("feed python3");
        let output = child.wait_with_output().expect("python3 output");
        assert!(output.status.success(), "python3 lv_number failed");
        let text = String::from_utf8(output.stdout).expect("ASCII");
        let theirs: Vec<&str> = text.lines().collect();
        assert_eq!(theirs.len(), values.len());
        for (v, want) in values.iter().zip(theirs) {
            assert_eq!(format_number(*v), want, "value {v:?}");
        }
    }

    // ------------------------------------------------------------------ writer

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
        let kind = |r: io::Result<LvmWriter<Vec<u8>>>| r.err().map(|e| e.kind());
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

    // ------------------------------------------------------------------ reader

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
