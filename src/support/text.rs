//! Text in messages: numbers as a person reads them, errors with their causes.

use std::fmt;

/// A number as an error message shows it: shortest round-trip decimal for ordinary
/// magnitudes, scientific notation for huge and tiny ones (`1e308`, not 309 digits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shown(pub f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

/// An error and its chain of causes, each once: `outer: cause: root` (some messages
/// already include their source's text).
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut message = e.to_string();
    let mut source = e.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        if !message.contains(&text) {
            message = format!("{message}: {text}");
        }
        source = cause.source();
    }
    message
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shown_numbers_stay_short() {
        assert_eq!(Shown(1e308).to_string(), "1e308");
        assert_eq!(Shown(84.0).to_string(), "84");
        assert_eq!(Shown(0.0062).to_string(), "0.0062");
        assert_eq!(Shown(-2.5e-7).to_string(), "-2.5e-7");
        assert_eq!(Shown(f64::NAN).to_string(), "NaN");
        assert_eq!(Shown(4294967296.0).to_string(), "4.294967296e9");
    }
}
