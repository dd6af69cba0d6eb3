//! PNG plot of an analysis: L5/S1 extension, lateral flexion and twist moments and
//! disc compression over time, one panel each, with the alert levels drawn as lines
//! and every alert shaded from its start to its end (orange: warning, red: critical).
//!
//! Long sessions are drawn as a min/max envelope per pixel column, so peaks survive.
//! A [`Decimator`] builds the series sample by sample in bounded memory (at most
//! [`MAX_BUCKETS`] buckets, each keeping its minimum and maximum), [`AlertSpans`] the
//! alert spans (at most [`MAX_SPANS`]).

use std::path::Path;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::pipeline::monitor::{Alert, Limits, Phase, Quantity, Severity};

/// Width and height of the image, px.
pub const SIZE: (u32, u32) = (1600, 1400);

/// The time series to plot: seconds from the first row and, per
/// [`Quantity::L5S1`], the values (N m, N).
pub struct Series {
    pub time_s: Vec<f64>,
    pub values: [Vec<f64>; 4],
}

/// Buckets a [`Decimator`] keeps at most: over twice the plot's width in pixels, so
/// each pixel column keeps its own extremes.
pub const MAX_BUCKETS: usize = 8192;

/// The smallest and largest finite value of one quantity in a bucket, with their
/// times (s).
#[derive(Debug, Clone, Copy)]
struct Extremes {
    lo: (f64, f64),
    hi: (f64, f64),
}

/// Consecutive samples taken together.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    /// Time of the first and the last sample, s.
    t: (f64, f64),
    samples: usize,
    values: [Option<Extremes>; 4],
}

impl Bucket {
    fn new(t: f64, values: [f64; 4]) -> Self {
        Bucket {
            t: (t, t),
            samples: 1,
            values: values.map(|v| {
                v.is_finite().then_some(Extremes {
                    lo: (t, v),
                    hi: (t, v),
                })
            }),
        }
    }

    /// This bucket followed by `next`.
    fn join(&mut self, next: &Bucket) {
        self.t.1 = next.t.1;
        self.samples += next.samples;
        for (a, b) in self.values.iter_mut().zip(&next.values) {
            *a = match (*a, *b) {
                (Some(a), Some(b)) => Some(Extremes {
                    lo: if b.lo.1 < a.lo.1 { b.lo } else { a.lo },
                    hi: if b.hi.1 > a.hi.1 { b.hi } else { a.hi },
                }),
                (a, b) => a.or(b),
            };
        }
    }
}

/// A [`Series`] built sample by sample in bounded memory: samples go into buckets of
/// one sample until there are [`MAX_BUCKETS`], then neighbouring buckets are joined
/// (and each bucket takes twice as many samples from then on). A bucket of one sample
/// is that sample; a longer one is two points at its first and last time holding its
/// extremes in the order they occurred, so a series of up to [`MAX_BUCKETS`] samples
/// is drawn exactly as given, and a longer one keeps every peak within a bucket's
/// time (under half a pixel column).
#[derive(Debug, Clone)]
pub struct Decimator {
    buckets: Vec<Bucket>,
    /// Samples per bucket.
    width: usize,
}

impl Default for Decimator {
    fn default() -> Self {
        Decimator {
            buckets: Vec::new(),
            width: 1,
        }
    }
}

impl Decimator {
    /// A sample at `t` (s) of the quantities of [`Quantity::L5S1`]; non-finite values
    /// are left out.
    pub fn push(&mut self, t: f64, values: [f64; 4]) {
        let bucket = Bucket::new(t, values);
        match self.buckets.last_mut() {
            Some(last) if last.samples < self.width => return last.join(&bucket),
            _ => self.buckets.push(bucket),
        }
        if self.buckets.len() > MAX_BUCKETS {
            let mut joined = Vec::with_capacity(MAX_BUCKETS);
            for pair in self.buckets.chunks(2) {
                let mut b = pair[0];
                if let Some(next) = pair.get(1) {
                    b.join(next);
                }
                joined.push(b);
            }
            self.buckets = joined;
            self.width *= 2;
        }
    }

    /// The series to draw.
    pub fn series(&self) -> Series {
        let mut s = Series {
            time_s: Vec::with_capacity(2 * self.buckets.len()),
            values: std::array::from_fn(|_| Vec::with_capacity(2 * self.buckets.len())),
        };
        for b in &self.buckets {
            let points = if b.samples == 1 { 1 } else { 2 };
            s.time_s.extend([b.t.0, b.t.1].iter().take(points));
            for (out, e) in s.values.iter_mut().zip(&b.values) {
                let (first, second) = match e {
                    None => (f64::NAN, f64::NAN),
                    Some(e) if e.lo.0 <= e.hi.0 => (e.lo.1, e.hi.1),
                    Some(e) => (e.hi.1, e.lo.1),
                };
                out.extend([first, second].iter().take(points));
            }
        }
        s
    }
}

/// Alert spans a plot keeps at most.
pub const MAX_SPANS: usize = 4096;

/// The end events of alerts (the spans a plot shades) in bounded memory: past
/// [`MAX_SPANS`], spans of one quantity and severity less than a gap apart are
/// joined, the gap doubling (from 1 s) until at most half as many are left. A joined
/// span runs from the first start to the last end, with the larger peak.
#[derive(Debug, Clone, Default)]
pub struct AlertSpans {
    spans: Vec<Alert>,
    gap_ns: u64,
}

impl AlertSpans {
    pub fn push(&mut self, alert: &Alert) {
        if alert.phase != Phase::End {
            return;
        }
        self.spans.push(*alert);
        if self.spans.len() > MAX_SPANS {
            self.join();
            while self.spans.len() > MAX_SPANS / 2 {
                self.gap_ns = self.gap_ns.saturating_mul(2).max(1_000_000_000);
                self.join();
            }
        }
    }

    fn join(&mut self) {
        let key = |a: &Alert| (a.quantity as u32, a.severity as u32, a.start_ns);
        self.spans.sort_by_key(key);
        let mut joined: Vec<Alert> = Vec::with_capacity(self.spans.len());
        for a in &self.spans {
            match joined.last_mut() {
                Some(last)
                    if (last.quantity, last.severity) == (a.quantity, a.severity)
                        && a.start_ns <= last.end_ns.saturating_add(self.gap_ns) =>
                {
                    last.end_ns = last.end_ns.max(a.end_ns);
                    last.peak = last.peak.max(a.peak);
                }
                _ => joined.push(*a),
            }
        }
        self.spans = joined;
    }

    /// The spans, as end events.
    pub fn spans(&self) -> &[Alert] {
        &self.spans
    }
}

/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("plotting {path}: {message}")]
pub struct PlotError {
    pub path: String,
    pub message: String,
}

/// Fill of an alert span.
pub const WARNING_FILL: RGBColor = RGBColor(255, 200, 120);
pub const CRITICAL_FILL: RGBColor = RGBColor(255, 140, 140);
const LINE: RGBColor = RGBColor(20, 60, 160);
const WARNING_LINE: RGBColor = RGBColor(230, 130, 0);
const CRITICAL_LINE: RGBColor = RGBColor(200, 0, 0);

const FONT: &str = "sans-serif";

/// Largest |value| an axis reaches (N m, N).
const PLOT_LIMIT: f64 = 1e9;

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // DejaVu Sans (Bitstream Vera licence) embedded by the `dejavu` crate.
        if plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_err() {
            tracing::warn!("embedded font not usable: plot labels will be missing");
        }
    });
}

/// Index ranges of the runs of `t` (s) without a break longer than five times the
/// median step.
pub fn runs(t: &[f64]) -> Vec<std::ops::Range<usize>> {
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    // With fewer than two times there is no step and no break.
    let median = steps.get(steps.len() / 2).copied().unwrap_or(0.0);
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..t.len() {
        if t[k] - t[k - 1] > 5.0 * median {
            out.push(start..k);
            start = k;
        }
    }
    out.push(start..t.len());
    out
}

/// At most `2 columns` points that keep each column's smallest and largest value, in
/// time order; non-finite values are left out.
pub fn envelope(t: &[f64], v: &[f64], columns: usize) -> Vec<(f64, f64)> {
    let (t, v): (Vec<f64>, Vec<f64>) = t
        .iter()
        .zip(v)
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .map(|(t, v)| (*t, *v))
        .unzip();
    let n = t.len();
    if n <= 2 * columns || columns == 0 {
        return t.into_iter().zip(v).collect();
    }
    let per = n.div_ceil(columns);
    let mut out = Vec::with_capacity(2 * columns);
    for start in (0..n).step_by(per) {
        let end = (start + per).min(n);
        let (mut lo, mut hi) = (start, start);
        for k in start..end {
            if v[k] < v[lo] {
                lo = k;
            }
            if v[k] > v[hi] {
                hi = k;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push((t[a], v[a]));
        if b != a {
            out.push((t[b], v[b]));
        }
    }
    out
}

/// Draws `series` of the L5/S1 quantities with `alerts` and the levels of `limits`
/// ([`quantities_png`]).
pub fn l5s1_png(
    path: &Path,
    title: &str,
    series: &Series,
    alerts: &[Alert],
    t0_ns: u64,
    limits: &Limits,
) -> Result<(), PlotError> {
    quantities_png(path, title, &Quantity::L5S1, series, alerts, t0_ns, limits)
}

/// Draws `series` (its values `k` are `quantities[k]`'s) with `alerts` (times in s from
/// the series' start, `t0_ns` the sensor time of that start) and the alert levels of
/// `limits` into a PNG at `path`, one panel per quantity.
pub fn quantities_png(
    path: &Path,
    title: &str,
    quantities: &[Quantity],
    series: &Series,
    alerts: &[Alert],
    t0_ns: u64,
    limits: &Limits,
) -> Result<(), PlotError> {
    register_font();
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let t_end = series.time_s.last().copied().unwrap_or(0.0).max(1e-3);
    let secs = |ns: u64| ns.saturating_sub(t0_ns) as f64 * 1e-9;
    let n = quantities.len().clamp(1, 4);
    let size = (SIZE.0, SIZE.1 * n as u32 / 4);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root.titled(title, (FONT, 26)).map_err(|e| err(&e))?;
    let panels = root.split_evenly((n, 1));
    for (k, (q, area)) in quantities.iter().zip(panels.iter()).enumerate() {
        let v = &series.values[k];
        let levels = limits.levels(*q);
        let two_sided = matches!(q, Quantity::LateralFlexion | Quantity::Twist);
        let finite = v.iter().copied().filter(|x| x.is_finite());
        let mut lo = finite.clone().fold(0.0f64, f64::min);
        let mut hi = finite.fold(0.0f64, f64::max);
        for l in [levels.warning, levels.critical].into_iter().flatten() {
            hi = hi.max(l);
            if two_sided {
                lo = lo.min(-l);
            }
        }
        // Absurd values (a corrupt input) are clipped rather than stretching the axis
        // beyond what the tick search can handle.
        let (lo, hi) = (lo.max(-PLOT_LIMIT), hi.min(PLOT_LIMIT));
        let pad = ((hi - lo) * 0.05).max(1.0);
        let (lo, hi) = (lo - pad, hi + pad);
        let name = q.title();
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .caption(name, (FONT, 20))
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..t_end, lo..hi)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(if q.unit().is_empty() { "score" } else { q.unit() })
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(|e| err(&e))?;
        let spans = alerts
            .iter()
            .filter(|a| a.phase == Phase::End && a.quantity == *q)
            .map(|a| {
                let fill = match a.severity {
                    Severity::Warning => WARNING_FILL,
                    Severity::Critical => CRITICAL_FILL,
                };
                Rectangle::new([(secs(a.start_ns), lo), (secs(a.end_ns), hi)], fill.filled())
            });
        chart.draw_series(spans).map_err(|e| err(&e))?;
        for (level, color) in [(levels.warning, WARNING_LINE), (levels.critical, CRITICAL_LINE)] {
            let Some(l) = level else { continue };
            let sides: &[f64] = if two_sided { &[1.0, -1.0] } else { &[1.0] };
            for s in sides {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(0.0, s * l), (t_end, s * l)],
                        8,
                        6,
                        color.stroke_width(2),
                    ))
                    .map_err(|e| err(&e))?;
            }
        }
        let columns = area.dim_in_pixel().0 as usize;
        // One line per run of data: a break is not drawn as if measured.
        let mut drawn = None;
        for run in runs(&series.time_s) {
            let share = (columns * run.len() / series.time_s.len().max(1)).max(1);
            let points = envelope(&series.time_s[run.clone()], &v[run], share);
            drawn = Some(
                chart
                    .draw_series(LineSeries::new(points, LINE.stroke_width(1)))
                    .map_err(|e| err(&e))?,
            );
        }
        let Some(drawn) = drawn else { continue };
        drawn
            .label("estimate")
            .legend(|(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], LINE.stroke_width(2)));
        if k == 0 {
            for (label, fill) in [("warning alert", WARNING_FILL), ("critical alert", CRITICAL_FILL)] {
                chart
                    .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())
                    .map_err(|e| err(&e))?
                    .label(label)
                    .legend(move |(x, y)| Rectangle::new([(x - 10, y - 6), (x + 10, y + 6)], fill.filled()));
            }
            for (label, color) in [("warning level", WARNING_LINE), ("critical level", CRITICAL_LINE)] {
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                    .map_err(|e| err(&e))?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new([(x - 10, y), (x + 10, y)], color.stroke_width(2))
                    });
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font((FONT, 15))
                .draw()
                .map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_at_breaks() {
        let t = [0.0, 0.01, 0.02, 0.03, 1.0, 1.01, 1.02, 5.0];
        assert_eq!(runs(&t), vec![0..4, 4..7, 7..8]);
        assert_eq!(runs(&[0.5]), vec![0..1]);
    }

    /// Corrupt values (infinite, NaN, absurdly large) are drawn clipped, not looped on.
    #[test]
    fn corrupt_values_still_plot() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.png");
        let t: Vec<f64> = (0..300).map(|k| k as f64 * 0.01).collect();
        let bad = |k: usize| match k % 50 {
            7 => f64::INFINITY,
            8 => f64::NEG_INFINITY,
            9 => f64::NAN,
            10 => f64::MAX,
            _ => k as f64,
        };
        let series = Series {
            values: std::array::from_fn(|_| (0..300).map(bad).collect()),
            time_s: t,
        };
        let (tx, rx) = std::sync::mpsc::channel();
        let p = path.clone();
        std::thread::spawn(move || {
            tx.send(l5s1_png(&p, "corrupt", &series, &[], 0, &Limits::default()).is_ok())
                .ok()
        });
        let done = rx.recv_timeout(std::time::Duration::from_secs(60));
        assert_eq!(done, Ok(true), "the plot did not finish");
        assert!(std::fs::metadata(&path).unwrap().len() > 1000);
    }

    /// Up to MAX_BUCKETS samples the decimated series is the series; beyond, it stays
    /// within 2 MAX_BUCKETS points and keeps the extremes of every stretch of
    /// 2 width samples, in time order.
    #[test]
    fn the_decimated_series_is_bounded_and_keeps_the_extremes() {
        let value = |k: usize| {
            let t = k as f64 * 0.01;
            [
                (t * 7.0).sin() + if k == 123_457 { 9.0 } else { 0.0 },
                -t,
                if k % 1000 == 3 { f64::NAN } else { 1.0 },
                if k == 99_999 { -5.0 } else { 0.0 },
            ]
        };
        let mut d = Decimator::default();
        for k in 0..MAX_BUCKETS {
            d.push(k as f64 * 0.01, value(k));
        }
        let s = d.series();
        assert_eq!(s.time_s.len(), MAX_BUCKETS);
        for k in [0, 3, 4_567, MAX_BUCKETS - 1] {
            for (series, v) in s.values.iter().zip(value(k)) {
                assert!(series[k] == v || (series[k].is_nan() && v.is_nan()));
            }
        }
        let n = 300_000;
        let mut d = Decimator::default();
        for k in 0..n {
            d.push(k as f64 * 0.01, value(k));
        }
        let s = d.series();
        assert!(s.time_s.len() <= 2 * MAX_BUCKETS && s.time_s.len() > MAX_BUCKETS);
        assert!(s.time_s.windows(2).all(|w| w[0] <= w[1]));
        assert_eq!(s.time_s.last(), Some(&((n - 1) as f64 * 0.01)));
        let max = |v: &[f64]| {
            v.iter()
                .copied()
                .filter(|x| x.is_finite())
                .fold(f64::MIN, f64::max)
        };
        let min = |v: &[f64]| {
            v.iter()
                .copied()
                .filter(|x| x.is_finite())
                .fold(f64::MAX, f64::min)
        };
        assert_eq!(max(&s.values[0]), value(123_457)[0]);
        assert_eq!(min(&s.values[1]), -((n - 1) as f64 * 0.01));
        assert_eq!((min(&s.values[2]), max(&s.values[2])), (1.0, 1.0));
        assert_eq!(min(&s.values[3]), -5.0);
    }

    fn span(quantity: Quantity, start_s: u64, end_s: u64) -> Alert {
        Alert {
            phase: Phase::End,
            quantity,
            severity: Severity::Warning,
            level: 1.0,
            start_ns: start_s * 1_000_000_000,
            end_ns: end_s * 1_000_000_000,
            peak: start_s as f64,
            impulse: 0.0,
            sequence: 0,
        }
    }

    /// Past MAX_SPANS the spans close together are joined, per quantity: the shaded
    /// time stays covered, and no two quantities' spans mix.
    #[test]
    fn alert_spans_are_bounded() {
        let mut spans = AlertSpans::default();
        for k in 0..3 * MAX_SPANS as u64 {
            spans.push(&span(Quantity::Compression, 3 * k, 3 * k + 1));
            let mut start = span(Quantity::Extension, 3 * k, 3 * k + 2);
            start.phase = Phase::Start;
            spans.push(&start);
        }
        spans.push(&span(Quantity::Extension, 100_000, 100_001));
        let s = spans.spans();
        assert!(s.len() <= MAX_SPANS && !s.is_empty());
        let compression: Vec<&Alert> = s.iter().filter(|a| a.quantity == Quantity::Compression).collect();
        assert_eq!(compression.iter().map(|a| a.start_ns).min(), Some(0));
        let last = 3 * (3 * MAX_SPANS as u64 - 1) + 1;
        assert_eq!(
            compression.iter().map(|a| a.end_ns).max(),
            Some(last * 1_000_000_000)
        );
        assert_eq!(
            compression.iter().map(|a| a.peak).fold(0.0, f64::max),
            (last - 1) as f64
        );
        assert_eq!(s.iter().filter(|a| a.quantity == Quantity::Extension).count(), 1);
    }

    #[test]
    fn the_envelope_keeps_every_columns_extremes_in_time_order() {
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * 0.01).collect();
        let v: Vec<f64> = t
            .iter()
            .map(|t| (t * 7.0).sin() + if (t - 50.0).abs() < 0.005 { 9.0 } else { 0.0 })
            .collect();
        let e = envelope(&t, &v, 100);
        assert!(e.len() <= 200);
        assert!(e.windows(2).all(|w| w[0].0 < w[1].0));
        let max = e.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let min = e.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert_eq!(max, v.iter().copied().fold(f64::MIN, f64::max));
        assert_eq!(min, v.iter().copied().fold(f64::MAX, f64::min));
        assert_eq!(envelope(&t[..50], &v[..50], 100).len(), 50);
        let holes = [0.0, f64::INFINITY, f64::NAN, 1.0];
        assert_eq!(
            envelope(&[0.0, 1.0, 2.0, 3.0], &holes, 100),
            vec![(0.0, 0.0), (3.0, 1.0)]
        );
    }
}
