//! Signed axis names in model files (`"x"`, `"-y"`, `"+z"`).

/// Parses a signed axis name (`"x"`, `"-y"`, `"+z"`) into (index, sign).
pub fn parse_axis(s: &str) -> Option<(usize, f64)> {
    let t = s.trim();
    let (sign, t) = match t.strip_prefix('-') {
        Some(r) => (-1.0, r),
        None => (1.0, t.strip_prefix('+').unwrap_or(t)),
    };
    let i = match t {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        _ => return None,
    };
    Some((i, sign))
}
