//! A table's frame rate: from its time column, the rate it states and the one given.

/// Rates `import` accepts, Hz (the paper's 2.5 Hz filter needs more than 5 Hz).
pub const RATE_RANGE_HZ: std::ops::RangeInclusive<f64> = 10.0..=10_000.0;

/// Where a rate came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateSource {
    /// The importer's option.
    Given,
    /// The table's header or comment.
    Stated,
    TimeColumn,
}

impl std::fmt::Display for RateSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RateSource::Given => "--rate",
            RateSource::Stated => "the stated rate",
            RateSource::TimeColumn => "the time column's rate",
        })
    }
}

/// Why a table has no usable rate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RateError {
    #[error("too few rows to tell the rate: give --rate")]
    TooFewRows,
    #[error("{from} {rate_hz} Hz disagrees with the time column's {shown_hz} Hz")]
    Disagrees {
        from: RateSource,
        rate_hz: f64,
        shown_hz: f64,
    },
    #[error("rate {} Hz is outside {}-{} Hz", crate::support::text::Shown(*rate_hz), RATE_RANGE_HZ.start(), RATE_RANGE_HZ.end())]
    OutOfRange { rate_hz: f64 },
}

/// The clock rate of a table's time column (s), Hz: the mean of the steps up to twice
/// the median, so gaps do not count and jitter and rounded times average out.
pub(crate) fn clock_rate(times: &[f64]) -> Option<f64> {
    let mut steps: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    let near: Vec<f64> = steps.into_iter().filter(|d| *d <= 2.0 * median).collect();
    let rate = near.len() as f64 / near.iter().sum::<f64>();
    rate.is_finite().then_some(rate)
}

/// [`clock_rate`] as a nominal rate: a whole Hz if within 0.5 %, else to 0.01 Hz.
pub(crate) fn rate_from_times(times: &[f64]) -> Option<f64> {
    clock_rate(times).map(|rate| {
        let whole = rate.round();
        if (rate - whole).abs() <= 0.005 * rate {
            whole
        } else {
            (rate * 100.0).round() / 100.0
        }
    })
}

/// The rate to import at, Hz: `given` if any, else the table's `stated` rate, else the
/// one its time column (`times`, s) shows. A given or stated rate more than 5 % from
/// the time column's is refused.
pub fn choose_rate(given: Option<f64>, stated: Option<f64>, times: &[f64]) -> Result<f64, RateError> {
    let shown = rate_from_times(times);
    let (rate_hz, from) = match (given, stated, shown) {
        (Some(r), ..) => (r, RateSource::Given),
        (None, Some(r), _) => (r, RateSource::Stated),
        (None, None, Some(s)) => (s, RateSource::TimeColumn),
        (None, None, None) => return Err(RateError::TooFewRows),
    };
    if let Some(shown_hz) = shown.filter(|s| (rate_hz - s).abs() > 0.05 * s) {
        return Err(RateError::Disagrees {
            from,
            rate_hz,
            shown_hz,
        });
    }
    if !RATE_RANGE_HZ.contains(&rate_hz) {
        return Err(RateError::OutOfRange { rate_hz });
    }
    Ok(rate_hz)
}
