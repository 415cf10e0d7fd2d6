//! The candump log format (`(1699999999.123456) can0 350#0011223344556677`), as can-utils'
//! `candump -l` writes it and `canplayer` replays it: one frame a line, the timestamp in seconds
//! with six decimals, the interface, then `ID#DATA` (3 hex digits for a standard identifier, 8
//! for an extended one; `ID#R` or `ID#Rn` for a remote frame). The driver writes every frame it
//! sends and receives here; [`parse_line`] reads a line back.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use super::protocol::Frame;

/// `350#0011223344556677` (the frame part of a line).
pub fn format_frame(f: &Frame) -> String {
    let mut s = if f.is_extended() {
        format!("{:08X}#", f.id())
    } else {
        format!("{:03X}#", f.id())
    };
    if f.is_remote() {
        s.push('R');
        if !f.is_empty() {
            s.push_str(&f.len().to_string());
        }
    } else {
        for b in f.data() {
            s.push_str(&format!("{b:02X}"));
        }
    }
    s
}

/// One log line, without the newline.
pub fn format_line(t_us: u64, iface: &str, f: &Frame) -> String {
    format!(
        "({:010}.{:06}) {iface} {}",
        t_us / 1_000_000,
        t_us % 1_000_000,
        format_frame(f)
    )
}

/// A parsed log line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub t_us: u64,
    pub iface: String,
    pub frame: Frame,
}

/// A line that is not a classic-CAN candump record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("not a candump log line ({why}): {line:?}")]
pub struct ParseError {
    pub why: &'static str,
    pub line: String,
}

/// Parse one line of a candump log (classic frames; CAN FD `##` lines are rejected).
pub fn parse_line(line: &str) -> Result<Record, ParseError> {
    let err = |why| ParseError {
        why,
        line: line.to_string(),
    };
    let mut parts = line.split_whitespace();
    let (ts, iface, body) = match (parts.next(), parts.next(), parts.next(), parts.next()) {
        (Some(t), Some(i), Some(b), None) => (t, i, b),
        _ => return Err(err("expected three fields")),
    };
    let ts = ts
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| err("timestamp not in parentheses"))?;
    let (secs, micros) = ts
        .split_once('.')
        .ok_or_else(|| err("timestamp without '.'"))?;
    if micros.len() != 6 || !secs.bytes().all(|b| b.is_ascii_digit()) || secs.is_empty() {
        return Err(err("timestamp not seconds.micros"));
    }
    let secs: u64 = secs.parse().map_err(|_| err("timestamp seconds"))?;
    let micros: u64 = micros.parse().map_err(|_| err("timestamp micros"))?;
    let t_us = secs
        .checked_mul(1_000_000)
        .and_then(|s| s.checked_add(micros))
        .ok_or_else(|| err("timestamp out of range"))?;
    let (id, data) = body.split_once('#').ok_or_else(|| err("no '#'"))?;
    let extended = match id.len() {
        3 => false,
        8 => true,
        _ => return Err(err("id is neither 3 nor 8 hex digits")),
    };
    if !id.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(err("id not hex"));
    }
    let id = u32::from_str_radix(id, 16).map_err(|_| err("id not hex"))?;
    let frame = if let Some(dlc) = data.strip_prefix('R') {
        let len = match dlc {
            "" => 0,
            d => d.parse::<usize>().map_err(|_| err("remote DLC"))?,
        };
        Frame::with_flags(id, extended, true, &[], len)
    } else {
        if data.starts_with('#') {
            return Err(err("CAN FD frame"));
        }
        if data.len() % 2 != 0 || !data.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(err("data not pairs of hex digits"));
        }
        let bytes: Vec<u8> = (0..data.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&data[i..i + 2], 16))
            .collect::<Result<_, _>>()
            .map_err(|_| err("data not hex"))?;
        Frame::with_flags(id, extended, false, &bytes, bytes.len())
    }
    .map_err(|_| err("not a classic CAN frame"))?;
    Ok(Record {
        t_us,
        iface: iface.to_string(),
        frame,
    })
}

/// Parse a whole log (every line must be a record).
pub fn parse_log(text: &str) -> Result<Vec<Record>, ParseError> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(parse_line)
        .collect()
}

/// Writes frames to a candump log file, buffered; flushed on [`CandumpWriter::flush`] and drop.
#[derive(Debug)]
pub struct CandumpWriter {
    out: BufWriter<File>,
    iface: String,
    path: PathBuf,
}

impl CandumpWriter {
    /// Create (truncate) `path`; `iface` is the interface name written on every line.
    pub fn create(path: &Path, iface: &str) -> io::Result<CandumpWriter> {
        let file = File::create(path)?;
        Ok(CandumpWriter {
            out: BufWriter::new(file),
            iface: iface.to_string(),
            path: path.to_path_buf(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn write(&mut self, t_us: u64, f: &Frame) -> io::Result<()> {
        writeln!(self.out, "{}", format_line(t_us, &self.iface, f))
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_format_as_candump_and_parse_back() {
        let f = Frame::new(0x350, &[0x00, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77]).unwrap();
        let line = format_line(1_699_999_999_123_456, "can0", &f);
        assert_eq!(line, "(1699999999.123456) can0 350#0011223344556677");
        let r = parse_line(&line).unwrap();
        assert_eq!(
            (r.t_us, r.iface.as_str(), r.frame),
            (1_699_999_999_123_456, "can0", f)
        );
        let empty = Frame::new(0x370, &[]).unwrap();
        assert_eq!(
            format_line(60_000, "emu0", &empty),
            "(0000000000.060000) emu0 370#"
        );
        let ext = Frame::with_flags(0x1234_5678, true, false, &[0xAB], 1).unwrap();
        assert_eq!(format_frame(&ext), "12345678#AB");
        let rtr = Frame::with_flags(0x37F, false, true, &[], 2).unwrap();
        assert_eq!(format_frame(&rtr), "37F#R2");
        for f in [empty, ext, rtr] {
            assert_eq!(parse_line(&format_line(5, "can1", &f)).unwrap().frame, f);
        }
    }

    #[test]
    fn our_lines_parse_with_the_socketcan_crates_reader_too() {
        let frames = [
            Frame::new(0x374, &[0, 0xFE, 0, 0, 0, 0, 0, 0]).unwrap(),
            Frame::new(0x37F, &[]).unwrap(),
        ];
        let text: String = frames
            .iter()
            .enumerate()
            .map(|(i, f)| format_line(1_000_000 + i as u64, "can0", f) + "\n")
            .collect();
        let mut reader = socketcan::dump::Reader::from_reader(text.as_bytes());
        let mut n = 0;
        while let Some(rec) = reader.next_record().unwrap() {
            use socketcan::EmbeddedFrame;
            let socketcan::CanAnyFrame::Normal(f) = rec.frame else {
                panic!("not a classic frame")
            };
            assert_eq!(f.data(), frames[n].data());
            assert_eq!(rec.t_us, 1_000_000 + n as u64);
            n += 1;
        }
        assert_eq!(n, 2);
    }

    #[test]
    fn bad_lines_are_errors_not_panics() {
        for bad in [
            "",
            "(1.5) can0 350#00",
            "(1.000000) can0 35#00",
            "(1.000000) can0 350#0",
            "(1.000000) can0 350#001122334455667788",
            "(1.000000) can0 350#zz",
            "(1.000000) can0 350##100",
            "1.000000 can0 350#00",
            "(1.000000) can0",
            "(99999999999999999999.000000) can0 350#",
            "(1.000000) can0 800#",
            "(1.000000) can0 350#R9",
            "(-1.000000) can0 350#",
            "(1.000000) can0 35é#00",
        ] {
            assert!(parse_line(bad).is_err(), "{bad:?} parsed");
        }
    }
}
