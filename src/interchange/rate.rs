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

/// Steps within this fraction above the smallest of a group are one step (jitter, a
/// microsecond clock at 120 Hz: 8333 and 8334 µs).
const STEP_TOLERANCE: f64 = 0.1;

/// Share of the steps the most common step must hold to tell the rate.
pub(crate) const CLEAR_SHARE: f64 = 0.5;

/// The most common step of a clock: the group of steps within [`STEP_TOLERANCE`] above
/// its smallest that holds the most of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CommonStep {
    /// The group's mean step, s.
    pub step_s: f64,
    /// The share of all steps in the group, 0–1.
    pub share: f64,
    /// The group's smallest and largest step, s.
    pub range: (f64, f64),
}

/// The most common of a clock's steps (s, per sample; non-positive ones left out), so
/// that lost samples (steps of whole multiples of the period) do not lower the rate as
/// a mean of steps would; `None` without steps. The caller decides whether its share
/// makes it clear.
pub(crate) fn common_step(steps: &[f64]) -> Option<CommonStep> {
    let mut s: Vec<f64> = steps
        .iter()
        .copied()
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let (mut best, mut end) = ((0, 0), 0);
    for start in 0..s.len() {
        while end < s.len() && s[end] <= s[start] * (1.0 + STEP_TOLERANCE) {
            end += 1;
        }
        if end - start > best.1 - best.0 {
            best = (start, end);
        }
    }
    let group = &s[best.0..best.1];
    Some(CommonStep {
        step_s: group.iter().sum::<f64>() / group.len() as f64,
        share: group.len() as f64 / s.len() as f64,
        range: (group[0], group[group.len() - 1]),
    })
}

/// A measured rate as a nominal one: a whole Hz if within 0.5 %, else to 0.01 Hz.
pub(crate) fn nominal(rate: f64) -> f64 {
    let whole = rate.round();
    if (rate - whole).abs() <= 0.005 * rate {
        whole
    } else {
        (rate * 100.0).round() / 100.0
    }
}

/// [`clock_rate`] as a nominal rate ([`nominal`]).
pub(crate) fn rate_from_times(times: &[f64]) -> Option<f64> {
    clock_rate(times).map(nominal)
}

/// The rate to import at, Hz: `given` if any, else the table's `stated` rate, else the
/// one its time column (`times`, s) shows. A given or stated rate more than 5 % from
/// the time column's is refused.
pub fn choose_rate(given: Option<f64>, stated: Option<f64>, times: &[f64]) -> Result<f64, RateError> {
    choose_shown_rate(given, stated, rate_from_times(times))
}

/// [`choose_rate`] with the rate the time column shows already told (`shown`, Hz).
pub(crate) fn choose_shown_rate(
    given: Option<f64>,
    stated: Option<f64>,
    shown: Option<f64>,
) -> Result<f64, RateError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_common_step_ignores_lost_samples_and_keeps_jitter() {
        // 120 Hz on a µs clock with every other sample lost in a third of the steps.
        let mut steps: Vec<f64> = (0..300).map(|k| [8333e-6, 8334e-6][k % 2]).collect();
        steps.extend((0..150).map(|k| [16_667e-6, 25_000e-6][k % 2]));
        let c = common_step(&steps).unwrap();
        assert!((c.share - 2.0 / 3.0).abs() < 1e-9, "{c:?}");
        assert_eq!(nominal(1.0 / c.step_s), 120.0);
        assert_eq!(c.range, (8333e-6, 8334e-6));
        // Milliseconds at 60 Hz: 16 and 17 ms steps are one step.
        let ms: Vec<f64> = (0..60).map(|k| [0.017, 0.017, 0.016][k % 3]).collect();
        assert_eq!(nominal(1.0 / common_step(&ms).unwrap().step_s), 60.0);
        // Steps spread over 5-25 ms: no step is common.
        let spread: Vec<f64> = (0..100).map(|k| 0.005 + 0.0002 * k as f64).collect();
        assert!(common_step(&spread).unwrap().share < 0.5);
        assert_eq!(common_step(&[0.0, -1.0]), None);
    }
}
