//! Numeric text tables (CSV, OpenSim storage) written fast: fixed decimals by integer
//! arithmetic instead of the formatter's exact-decimal path, one reused line buffer.
//!
//! A value is rounded as `round(|v| 10^d)`, so at an exact decimal halfway point the
//! last digit may differ by one from `format!("{v:.d$}")`; `-0.000` is written `0.000`.
//!
//! No table holds a non-finite number: [`TableWriter`] refuses a row with a NaN or an
//! infinite cell, writes the rows around it, and [`TableWriter::finish`] fails naming
//! each refused row (line, first cell, column) unless the caller took them over with
//! [`TableWriter::take_refused`] to report them itself.

use std::fmt;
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

/// A row not written because a cell was not finite.
#[derive(Debug, Clone, PartialEq)]
pub struct RefusedRow {
    /// 1-based line of the output the row would have been.
    pub line: u64,
    /// The row's first cell as text (its time or number) and that column's name.
    pub key: String,
    pub key_name: String,
    /// 1-based column of the first non-finite cell, its name in the header and value.
    pub column: usize,
    pub name: String,
    pub value: f64,
}

impl fmt::Display for RefusedRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "line {} ({} {}): column `{}`: {}",
            self.line, self.key_name, self.key, self.name, self.value
        )
    }
}

/// Rows a table refused (the first [`NonFiniteRows::LISTED`] of them) and how many.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{count} row(s) not written because a value is not finite: {}{}",
    listed.iter().map(|r| r.to_string()).collect::<Vec<_>>().join("; "),
    if *count > listed.len() { format!("; and {} more", count - listed.len()) } else { String::new() }
)]
pub struct NonFiniteRows {
    pub count: usize,
    pub listed: Vec<RefusedRow>,
}

impl NonFiniteRows {
    pub const LISTED: usize = 10;
}

/// Writes rows of cells separated by `sep` (`,` for CSV, tab for OpenSim storage).
/// Column names, for the report of refused rows, are the cells of the last line given
/// to [`Self::line`] (the header row).
pub struct TableWriter<W: Write> {
    out: W,
    line: Vec<u8>,
    sep: u8,
    /// Lines written or refused so far.
    lines: u64,
    columns: Vec<String>,
    /// Cells of the current row so far.
    cell: usize,
    /// The current row's first non-finite cell: (1-based column, value).
    non_finite: Option<(usize, f64)>,
    refused: NonFiniteRows,
}

impl<W: Write> TableWriter<W> {
    pub fn new(out: W, sep: u8) -> Self {
        TableWriter {
            out,
            line: Vec::with_capacity(1024),
            sep,
            lines: 0,
            columns: Vec::new(),
            cell: 0,
            non_finite: None,
            refused: NonFiniteRows {
                count: 0,
                listed: Vec::new(),
            },
        }
    }

    /// A writer of the rows that go behind `header`, which is written elsewhere (a
    /// header that states the row count): lines are counted and columns named as if
    /// `header` had been written first.
    pub fn behind(out: W, sep: u8, header: &str) -> Self {
        let mut t = Self::new(out, sep);
        t.lines = header.matches('\n').count() as u64 + 1;
        let last = header.rsplit('\n').next().unwrap_or_default();
        t.columns = last.split(sep as char).map(str::to_string).collect();
        t
    }

    /// Writes `text` and a newline as it is (headers).
    pub fn line(&mut self, text: &str) -> std::io::Result<()> {
        self.lines += text.matches('\n').count() as u64 + 1;
        let last = text.rsplit('\n').next().unwrap_or_default();
        self.columns = last.split(self.sep as char).map(str::to_string).collect();
        self.out.write_all(text.as_bytes())?;
        self.out.write_all(b"\n")
    }

    fn next_cell(&mut self) {
        if self.cell > 0 {
            self.line.push(self.sep);
        }
        self.cell += 1;
    }

    fn check(&mut self, v: f64) {
        if !v.is_finite() && self.non_finite.is_none() {
            self.non_finite = Some((self.cell, v));
        }
    }

    /// A number with `decimals` digits after the point.
    pub fn num(&mut self, v: f64, decimals: usize) -> &mut Self {
        self.next_cell();
        self.check(v);
        push_fixed(&mut self.line, v, decimals);
        self
    }

    /// A number as the shortest decimal that reads back as exactly `v`.
    pub fn exact(&mut self, v: f64) -> &mut Self {
        self.next_cell();
        self.check(v);
        let _ = write!(self.line, "{v}");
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

    /// A text cell quoted as RFC 4180 has it (in double quotes, each `"` doubled), for
    /// text that may hold the separator.
    pub fn quoted(&mut self, s: &str) -> &mut Self {
        self.next_cell();
        self.line.push(b'"');
        for b in s.bytes() {
            if b == b'"' {
                self.line.push(b'"');
            }
            self.line.push(b);
        }
        self.line.push(b'"');
        self
    }

    /// Ends the row (an empty row is written as an empty line); a row with a
    /// non-finite cell is refused instead.
    pub fn end_row(&mut self) -> std::io::Result<()> {
        self.lines += 1;
        let r = match self.non_finite.take() {
            None => {
                self.line.push(b'\n');
                self.out.write_all(&self.line)
            }
            Some((column, value)) => {
                self.refuse(column, value);
                Ok(())
            }
        };
        self.line.clear();
        self.cell = 0;
        r
    }

    fn refuse(&mut self, column: usize, value: f64) {
        self.refused.count += 1;
        if self.refused.listed.len() >= NonFiniteRows::LISTED {
            return;
        }
        let name = |k: usize| {
            self.columns
                .get(k - 1)
                .cloned()
                .unwrap_or_else(|| format!("column {k}"))
        };
        let first = self.line.split(|&b| b == self.sep).next().unwrap_or_default();
        self.refused.listed.push(RefusedRow {
            line: self.lines,
            key: String::from_utf8_lossy(first).into_owned(),
            key_name: name(1),
            column,
            name: name(column),
            value,
        });
    }

    /// The rows refused since the last call, for a caller that reports them itself;
    /// [`Self::finish`] no longer fails for them.
    pub fn take_refused(&mut self) -> Vec<RefusedRow> {
        self.refused.count = 0;
        std::mem::take(&mut self.refused.listed)
    }

    /// Flushes and returns the writer; fails with [`NonFiniteRows`] (as
    /// [`std::io::ErrorKind::InvalidData`]) when rows were refused.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        if self.refused.count > 0 {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidData, self.refused));
        }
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

    #[test]
    fn a_row_with_a_non_finite_cell_is_refused_and_finish_names_it() {
        let mut t = TableWriter::new(Vec::new(), b',');
        t.line("# a comment\ntime_s,a,b").unwrap();
        for (time, b) in [(0.0, 1.0), (0.01, f64::INFINITY), (0.02, 2.0)] {
            t.num(time, 3).exact(0.5).num(b, 1);
            t.end_row().unwrap();
        }
        let e = t.finish().unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        let refused = e.get_ref().unwrap().downcast_ref::<NonFiniteRows>().unwrap();
        assert_eq!(refused.count, 1);
        assert_eq!(
            refused.listed[0].to_string(),
            "line 4 (time_s 0.010): column `b`: inf"
        );
    }

    #[test]
    fn refused_rows_taken_over_by_the_caller_do_not_fail_finish() {
        let mut t = TableWriter::new(Vec::new(), b',');
        t.line("time,x").unwrap();
        t.exact(1.0).exact(f64::NAN);
        t.end_row().unwrap();
        t.exact(2.0).exact(3.0);
        t.end_row().unwrap();
        let taken = t.take_refused();
        assert_eq!((taken.len(), taken[0].line, taken[0].column), (1, 2, 2));
        let out = String::from_utf8(t.finish().unwrap()).unwrap();
        assert_eq!(out, "time,x\n2,3\n");
    }
}
