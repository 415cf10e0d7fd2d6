//! Number text of LVM files: what LabVIEW writes for a double, what that
//! text reads back as ([`recorded_value`]), and the `X0` cells. Pure functions on `f64`; the
//! unit is whatever the column holds (seconds for x, the Y unit for values). The decimal comma
//! is a parameter (`point`) so the writer formats straight into its row buffer.

use std::fmt::Write as _;

/// Format a number as LabVIEW writes it.
///
/// x = 0 or -4 ≤ floor(log10|x|) ≤ 6 → fixed with 6 decimals, exact binary ties rounded toward
/// zero (0.0234375 → "0.023437"); otherwise a mantissa with 6 decimals, `E`, explicit sign and
/// unpadded exponent ("1.953125E-5", "1.000000E+7"), ties there rounded half away from zero as
/// the reference generator does (LabVIEW's behaviour is unconfirmed). NaN → "NaN",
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

/// Append the LVM text of `x` with `point` as the decimal separator.
pub(super) fn push_number(out: &mut Vec<u8>, x: f64, point: u8) {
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

/// The value a number reads back as from its LVM text (what [`format_number`] writes, parsed):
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
pub(super) fn format_x0(x: f64, point: u8) -> Vec<u8> {
    let text = format!("{x:.16E}");
    let text = match text.split_once('E') {
        Some((m, e)) if !e.starts_with('-') => format!("{m}E+{e}"),
        _ => text,
    };
    text.bytes()
        .map(|b| if b == b'.' { point } else { b })
        .collect()
}

pub(super) fn push_u64(out: &mut Vec<u8>, mut v: u64) {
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

#[cfg(test)]
mod tests {
    //! Pins: number text against every example of LabVIEW's number text and, value for value, against the reference
    //! generator's `lv_number`; `recorded_value` against the text read back.

    use std::io::Write as _;
    use std::process::Command;

    use super::*;
    use crate::io::lvm::test_support::*;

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
}
