//! PNG plot of an analysis: L5/S1 extension, lateral flexion and twist moments and
//! disc compression over time, one panel each, with the alert levels drawn as lines
//! and every alert shaded from its start to its end (orange: warning, red: critical).
//!
//! Long sessions are drawn as a min/max envelope per pixel column, so peaks survive.

use std::path::Path;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::pipeline::monitor::{Alert, Limits, Phase, Quantity, Severity};

/// Width and height of the image, px.
pub const SIZE: (u32, u32) = (1600, 1400);

/// The time series to plot: seconds from the first row and, per
/// [`Quantity::ALL`], the values (N m, N).
pub struct Series {
    pub time_s: Vec<f64>,
    pub values: [Vec<f64>; 4],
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

/// Draws `series` with `alerts` (times in s from the series' start, `t0_ns` the
/// sensor time of that start) and the alert levels of `limits` into a PNG at `path`.
pub fn l5s1_png(
    path: &Path,
    title: &str,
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
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root.titled(title, (FONT, 26)).map_err(|e| err(&e))?;
    let panels = root.split_evenly((4, 1));
    for (k, (q, area)) in Quantity::ALL.iter().zip(panels.iter()).enumerate() {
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
        let name = match q {
            Quantity::Extension => "L5/S1 extension moment",
            Quantity::LateralFlexion => "L5/S1 lateral flexion moment",
            Quantity::Twist => "L5/S1 twist moment",
            Quantity::Compression => "L5/S1 compression",
        };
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
            .y_desc(q.unit())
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
