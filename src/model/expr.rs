//! Scalars in model files: a plain number, or a short expression such as
//! `"pi/2"`, `"-pi"`, `"-l1"` or `"0.5*l10"` that names a constant or a length.

use ahash::AHashMap;
use serde::{Deserialize, Serialize};

/// A number or an expression `[+-][factor*](pi|<length name>|<number>)[/divisor]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Scalar {
    Number(f64),
    Expr(String),
}

impl Default for Scalar {
    fn default() -> Self {
        Scalar::Number(0.0)
    }
}

impl From<f64> for Scalar {
    fn from(v: f64) -> Self {
        Scalar::Number(v)
    }
}

impl Scalar {
    /// Evaluates the scalar; `lengths` maps length names to metres.
    pub fn eval(&self, lengths: &AHashMap<String, f64>) -> Result<f64, String> {
        match self {
            Scalar::Number(v) => Ok(*v),
            Scalar::Expr(s) => eval_expr(s, lengths),
        }
    }

    /// The length name this scalar refers to, if it is of the form `[-]name`.
    pub fn length_name(&self) -> Option<&str> {
        match self {
            Scalar::Expr(s) => {
                let t = s.trim().trim_start_matches(['-', '+']).trim();
                let t = t.rsplit('*').next().unwrap_or(t).trim();
                let t = t.split('/').next().unwrap_or(t).trim();
                (t != "pi" && t.parse::<f64>().is_err()).then_some(t)
            }
            Scalar::Number(_) => None,
        }
    }
}

fn parse_number(s: &str, what: &str, whole: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("`{whole}`: {what} `{}` is not a number", s.trim()))
}

fn eval_expr(s: &str, lengths: &AHashMap<String, f64>) -> Result<f64, String> {
    let whole = s;
    let mut t = s.trim();
    let mut sign = 1.0;
    if let Some(rest) = t.strip_prefix('-') {
        sign = -1.0;
        t = rest.trim_start();
    } else if let Some(rest) = t.strip_prefix('+') {
        t = rest.trim_start();
    }
    let (factor, t) = match t.split_once('*') {
        Some((f, rest)) => (parse_number(f, "factor", whole)?, rest.trim()),
        None => (1.0, t),
    };
    let (atom, divisor) = match t.split_once('/') {
        Some((a, d)) => (a.trim(), parse_number(d, "divisor", whole)?),
        None => (t, 1.0),
    };
    if divisor == 0.0 {
        return Err(format!("`{whole}`: division by zero"));
    }
    let value = if atom == "pi" {
        std::f64::consts::PI
    } else if let Ok(v) = atom.parse::<f64>() {
        v
    } else if let Some(v) = lengths.get(atom) {
        *v
    } else if atom.is_empty() {
        return Err(format!("`{whole}`: empty expression"));
    } else {
        return Err(format!(
            "`{whole}`: `{atom}` is neither `pi`, a number nor a length in [lengths]"
        ));
    };
    Ok(sign * factor * value / divisor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn expressions() {
        let mut l = AHashMap::new();
        l.insert("l1".to_string(), 0.24);
        let e = |s: &str| Scalar::Expr(s.into()).eval(&l);
        assert_eq!(e("pi/2").unwrap(), PI / 2.0);
        assert_eq!(e("-pi/2").unwrap(), -PI / 2.0);
        assert_eq!(e("-l1").unwrap(), -0.24);
        assert_eq!(e("0.5*l1").unwrap(), 0.12);
        assert_eq!(e("1.5").unwrap(), 1.5);
        assert!(e("l2").unwrap_err().contains("`l2`"));
        assert!(e("pi/0").is_err());
        assert!(e("x*l1").unwrap_err().contains("factor"));
        assert_eq!(Scalar::Expr("-l1".into()).length_name(), Some("l1"));
        assert_eq!(Scalar::Expr("-pi/2".into()).length_name(), None);
    }
}
