//! Numeric text tables (CSV, OpenSim storage) written fast: fixed decimals by integer
//! arithmetic instead of the formatter's exact-decimal path, one reused line buffer.
//!
//! A value is rounded as `round(|v| 10^d)`, so at an exact decimal halfway point the
//! last digit may differ by one from `format!("{v:.d$}")`; `-0.000` is written `0.000`.

use std::io::Write;

/// Largest scaled magnitude `|v| 10^d` written by integer arithmetic: below it the
/// product's rounding error is under 1e-4 of the last digit; beyond it, and for NaN
/// and infinities, the standard formatter.
const MAX_SCALED: f64 = 1.0e12;

/// Appends `v` with `decimals` (at most 9) digits after the point.
pub fn push_fixed(buf: &mut Vec<u8>, v: f64, decimals: usize) {
    let d = decimals.min(9);
    let p = 10u64.pow(d as u32);
    let scaled = (v.abs() * p as f64).round();
    if scaled.is_nan() || scaled >= MAX_SCALED {
        let _ = write!(buf, "{v:.d$}");
        return;
    }
    let n = scaled as u64;
    if v.is_sign_negative() && n != 0 {
        buf.push(b'-');
    }
    push_u64(buf, n / p);
    if d > 0 {
        buf.push(b'.');
        push_digits(buf, n % p, d);
    }
}

/// Appends `n` in decimal.
pub fn push_u64(buf: &mut Vec<u8>, mut n: u64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    buf.extend_from_slice(&tmp[i..]);
}

/// Appends the low `width` decimal digits of `n`, zero-padded.
fn push_digits(buf: &mut Vec<u8>, mut n: u64, width: usize) {
    let start = buf.len();
    buf.resize(start + width, b'0');
    for k in (start..start + width).rev() {
        buf[k] = b'0' + (n % 10) as u8;
        n /= 10;
    }
}

/// Writes rows of cells separated by `sep` (`,` for CSV, tab for OpenSim storage).
pub struct TableWriter<W: Write> {
    out: W,
    line: Vec<u8>,
    sep: u8,
}

impl<W: Write> TableWriter<W> {
    pub fn new(out: W, sep: u8) -> Self {
        TableWriter {
            out,
            line: Vec::with_capacity(1024),
            sep,
        }
    }

    /// Writes `text` and a newline as it is (headers).
    pub fn line(&mut self, text: &str) -> std::io::Result<()> {
        self.out.write_all(text.as_bytes())?;
        self.out.write_all(b"\n")
    }

    fn next_cell(&mut self) {
        if !self.line.is_empty() {
            self.line.push(self.sep);
        }
    }

    /// A number with `decimals` digits after the point.
    pub fn num(&mut self, v: f64, decimals: usize) -> &mut Self {
        self.next_cell();
        push_fixed(&mut self.line, v, decimals);
        self
    }

    pub fn int(&mut self, v: u64) -> &mut Self {
        self.next_cell();
        push_u64(&mut self.line, v);
        self
    }

    pub fn text(&mut self, s: &str) -> &mut Self {
        self.next_cell();
        self.line.extend_from_slice(s.as_bytes());
        self
    }

    /// Ends the row (an empty row is written as an empty line).
    pub fn end_row(&mut self) -> std::io::Result<()> {
        self.line.push(b'\n');
        let r = self.out.write_all(&self.line);
        self.line.clear();
        r
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn fixed(v: f64, d: usize) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, v, d);
        String::from_utf8(b).unwrap()
    }

    #[test]
    fn matches_the_standard_formatter_except_at_halfway_points() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut differ = 0;
        for k in 0..20_000 {
            let d = k % 10;
            let v = rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-8..12));
            let (ours, std) = (fixed(v, d), format!("{v:.d$}"));
            let got: f64 = ours.parse().unwrap();
            assert!(
                (got - v).abs() <= 0.5 * 10f64.powi(-(d as i32)) * (1.0 + 1e-9) + v.abs() * 4e-16,
                "{v} with {d} decimals: {ours}"
            );
            if ours != std && std.trim_start_matches('-') != ours {
                differ += 1;
            }
        }
        assert!(differ <= 20, "{differ} of 20000 differ from the formatter");
    }

    #[test]
    fn edge_values() {
        assert_eq!(fixed(0.0, 3), "0.000");
        assert_eq!(fixed(-0.0004, 3), "0.000");
        assert_eq!(fixed(-1.5, 0), "-2");
        assert_eq!(fixed(12.3456, 2), "12.35");
        assert_eq!(fixed(0.05, 1), "0.1");
        assert_eq!(fixed(1e300, 2), format!("{:.2}", 1e300));
        assert_eq!(fixed(f64::NAN, 3), "NaN");
        assert_eq!(fixed(f64::NEG_INFINITY, 3), "-inf");
        let mut b = Vec::new();
        push_u64(&mut b, u64::MAX);
        assert_eq!(String::from_utf8(b).unwrap(), u64::MAX.to_string());
    }
}
