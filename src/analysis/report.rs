//! `report.html`: one self-contained page per analysed session, readable offline and
//! printable: the L5/S1 moments and compression as inline SVG with the alert levels
//! and spans, the per-lift peak table (the cells of `lifts.csv`, formatted by the same
//! function), the alerts, the session's layout and calibration facts, and the command
//! that made it. No script, no external resource; the content-security policy in the
//! page forbids loading any.

use std::fmt::Write as _;

use super::analyze::Lift;
use super::cells::{action_level_rows, niosh_flags};
use super::plot::{envelope, Series};
use crate::pipeline::ergonomics::TimeAtLevel;
use crate::pipeline::monitor::{Alert, Limits, Quantity, Severity};
use crate::scores::niosh::End;
use crate::support::table::push_fixed;

/// What the report says besides the series: its title, the command, and facts as
/// (name, value) pairs in display order.
#[derive(Debug, Clone, Default)]
pub struct ReportSpec {
    pub title: String,
    pub command: String,
    pub facts: Vec<(String, String)>,
}

/// Points per chart at most (pairs of extremes per column).
const COLUMNS: usize = 900;
const W: f64 = 960.0;
const H: f64 = 170.0;
const PAD_L: f64 = 56.0;

/// `v` formatted as `lifts.csv` formats it.
fn fixed(v: f64, decimals: usize) -> String {
    let mut b = Vec::with_capacity(16);
    push_fixed(&mut b, v, decimals);
    String::from_utf8(b).unwrap_or_default()
}

/// Text for HTML element content and attribute values.
fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '&' => o.push_str("&amp;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c => o.push(c),
        }
    }
    o
}

/// `q`'s chart of `series.values[k]`.
fn chart(
    out: &mut String,
    q: Quantity,
    k: usize,
    series: &Series,
    spans: &[Alert],
    t0_ns: u64,
    limits: &Limits,
) {
    let title = if q.unit().is_empty() {
        q.title().to_string()
    } else {
        format!("{}, {}", q.title(), q.unit())
    };
    let pts = envelope(&series.time_s, &series.values[k], COLUMNS);
    let t_end = series.time_s.last().copied().unwrap_or(1.0).max(1e-3);
    let levels = limits.levels(q);
    let both = matches!(q, Quantity::LateralFlexion | Quantity::Twist);
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for &(_, v) in &pts {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    for l in [levels.warning, levels.critical].into_iter().flatten() {
        hi = hi.max(l * 1.05);
        if both {
            lo = lo.min(-l * 1.05);
        }
    }
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    let x = |t: f64| PAD_L + (W - PAD_L - 8.0) * (t / t_end);
    let y = |v: f64| H - 18.0 - (H - 26.0) * (v - lo) / (hi - lo);
    let _ = write!(
        out,
        "<figure class=\"chart\" data-quantity=\"{}\"><figcaption>{}</figcaption><svg viewBox=\"0 0 {W} {H}\" role=\"img\" aria-label=\"{}\">",
        q.name(),
        title,
        title
    );
    let secs = |ns: u64| ns.saturating_sub(t0_ns) as f64 * 1e-9;
    for a in spans.iter().filter(|a| a.quantity == q) {
        let (x0, x1) = (x(secs(a.start_ns)), x(secs(a.end_ns)));
        let _ = write!(
            out,
            "<rect class=\"span sev{}\" x=\"{x0:.1}\" y=\"0\" width=\"{:.1}\" height=\"{:.1}\"/>",
            a.severity as u32,
            (x1 - x0).max(1.0),
            H - 18.0
        );
    }
    let _ = write!(
        out,
        "<line class=\"zero\" x1=\"{PAD_L}\" x2=\"{W}\" y1=\"{0:.1}\" y2=\"{0:.1}\"/>",
        y(0.0)
    );
    for (l, class) in [(levels.warning, "warn"), (levels.critical, "crit")] {
        if let Some(l) = l {
            for v in if both { vec![l, -l] } else { vec![l] } {
                let _ = write!(
                    out,
                    "<line class=\"{class}\" x1=\"{PAD_L}\" x2=\"{W}\" y1=\"{0:.1}\" y2=\"{0:.1}\"/>",
                    y(v)
                );
            }
        }
    }
    out.push_str("<polyline class=\"trace\" points=\"");
    for &(t, v) in &pts {
        let _ = write!(out, "{:.1},{:.1} ", x(t), y(v));
    }
    out.push_str("\"/>");
    let _ = write!(
        out,
        "<text x=\"2\" y=\"12\">{}</text><text x=\"2\" y=\"{:.0}\">{}</text>",
        fixed(hi, 0),
        H - 20.0,
        fixed(lo, 0)
    );
    let step = [
        1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0,
    ]
    .into_iter()
    .find(|s| t_end / s <= 8.0)
    .unwrap_or(7200.0);
    for i in 0..=(t_end / step) as usize {
        let t = step * i as f64;
        let _ = write!(
            out,
            "<text class=\"tick\" x=\"{:.1}\" y=\"{:.0}\">{} s</text>",
            x(t),
            H - 4.0,
            fixed(t, 0)
        );
    }
    out.push_str("</svg></figure>\n");
}

const STYLE: &str = "body{font:13px/1.4 system-ui,sans-serif;margin:18px;color:#222;max-width:1000px}\
h1{font-size:20px;margin:0 0 4px}h2{font-size:15px;margin:18px 0 6px}\
table{border-collapse:collapse;font-variant-numeric:tabular-nums}\
th,td{border-bottom:1px solid #ddd;padding:2px 8px;text-align:right}th{background:#f2f2f2}\
td.l,th.l{text-align:left}dl{display:grid;grid-template-columns:max-content 1fr;gap:2px 14px;margin:0}\
dt{color:#555}dd{margin:0}pre{background:#f5f5f5;padding:6px;white-space:pre-wrap;word-break:break-all}\
figure{margin:6px 0;break-inside:avoid}figcaption{font-size:12px;color:#444}svg{width:100%;height:auto}\
svg text{font-size:10px;fill:#555}svg .tick{text-anchor:middle}.trace{fill:none;stroke:#1f5fbf;stroke-width:1}\
.zero{stroke:#bbb}.warn{stroke:#e69500;stroke-dasharray:6 4}.crit{stroke:#d22}\
.span.sev1{fill:rgba(240,160,0,.2)}.span.sev2{fill:rgba(220,40,40,.22)}\
@media print{body{margin:0}h2{break-after:avoid}table{break-inside:auto}tr{break-inside:avoid}}";

/// The report's HTML: `series` and `spans` as the plot keeps them (times in s from
/// the session's first frame, whose sensor time is `t0_ns`), `lifts` as `lifts.csv`
/// has them.
/// `scores` holds RULA (values 0) and REBA (values 1) as the scores plot keeps them,
/// `time_at_level` the time at each action level.
#[allow(clippy::too_many_arguments)]
pub fn report_html(
    spec: &ReportSpec,
    series: &Series,
    spans: &[Alert],
    t0_ns: u64,
    limits: &Limits,
    lifts: &[Lift],
    scores: &Series,
    time_at_level: &TimeAtLevel,
) -> String {
    let mut o = String::with_capacity(256 * 1024);
    let _ = write!(
        o,
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; style-src 'unsafe-inline'\">\
         <title>{}</title><style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
        esc(&spec.title),
        esc(&spec.title)
    );
    o.push_str("<h2>Session</h2><dl id=\"facts\">");
    for (k, v) in &spec.facts {
        let _ = write!(o, "<dt>{}</dt><dd>{}</dd>", esc(k), esc(v));
    }
    o.push_str("</dl>\n<h2>L5/S1 loads</h2>\n");
    for (k, q) in Quantity::L5S1.into_iter().enumerate() {
        chart(&mut o, q, k, series, spans, t0_ns, limits);
    }
    o.push_str("<p>dashed: warning level; solid red: critical level; shaded: alerts (orange warning, red critical).</p>\n");
    o.push_str(
        "<h2>Peaks per lift</h2><table id=\"lifts\"><thead><tr><th>lift</th><th>start_s</th><th>end_s</th>\
         <th>peak_extension_nm</th><th>peak_lateral_flexion_nm</th><th>peak_twist_nm</th><th>peak_compression_n</th></tr></thead><tbody>",
    );
    let secs = |ns: u64| ns.saturating_sub(t0_ns) as f64 * 1e-9;
    for (i, l) in lifts.iter().enumerate() {
        let _ = write!(
            o,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            i + 1,
            fixed(secs(l.start_ns), 3),
            fixed(secs(l.end_ns), 3),
            fixed(l.peaks[0], 1),
            fixed(l.peaks[1], 1),
            fixed(l.peaks[2], 1),
            fixed(l.peaks[3], 0)
        );
    }
    if lifts.is_empty() {
        o.push_str("<tr><td class=\"l\" colspan=\"7\">no lifts</td></tr>");
    }
    o.push_str("</tbody></table>\n");
    niosh_table(&mut o, lifts);
    o.push_str("<h2>RULA and REBA</h2>\n");
    for (k, q) in [Quantity::Rula, Quantity::Reba].into_iter().enumerate() {
        chart(&mut o, q, k, scores, spans, t0_ns, limits);
    }
    levels_table(&mut o, time_at_level);
    o.push_str("<h2>Alerts</h2><table id=\"alerts\"><thead><tr><th class=\"l\">quantity</th><th class=\"l\">severity</th><th>level</th><th>start, s</th><th>end, s</th><th>duration, s</th><th>peak</th><th>impulse</th></tr></thead><tbody>");
    for a in spans {
        let unit = a.quantity.unit();
        let _ = write!(
            o,
            "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{} {unit}</td><td>{}</td><td>{}</td><td>{}</td><td>{} {unit}</td><td>{} {unit} s</td></tr>",
            a.quantity.name().replace('_', " "),
            if a.severity == Severity::Critical { "critical" } else { "warning" },
            fixed(a.level, 0),
            fixed(secs(a.start_ns), 2),
            fixed(secs(a.end_ns), 2),
            fixed(secs(a.end_ns) - secs(a.start_ns), 2),
            if a.peak.is_finite() {
                fixed(a.peak, if a.quantity.is_l5s1() { 0 } else { 2 })
            } else {
                "beyond range".to_string()
            },
            fixed(a.impulse, 0)
        );
    }
    if spans.is_empty() {
        o.push_str("<tr><td class=\"l\" colspan=\"8\">no alerts</td></tr>");
    }
    let _ = write!(
        o,
        "</tbody></table>\n<h2>Made by</h2><pre id=\"command\">{}</pre>\n</body></html>\n",
        esc(&spec.command)
    );
    o
}

/// The columns of `lifts.csv` the NIOSH table shows (the multipliers stay in the file).
pub const NIOSH_COLUMNS: [&str; 17] = [
    "lift",
    "load_kg",
    "frequency_per_min",
    "travel_cm",
    "origin_h_cm",
    "origin_v_cm",
    "origin_a_deg",
    "origin_rwl_kg",
    "origin_li",
    "destination_h_cm",
    "destination_v_cm",
    "destination_a_deg",
    "destination_rwl_kg",
    "destination_li",
    "lifting_index",
    "governing",
    "niosh_flags",
];

/// The NIOSH equation of every lift with a hand load, cells as `lifts.csv` has them.
fn niosh_table(o: &mut String, lifts: &[Lift]) {
    o.push_str("<h2>NIOSH lifting equation per lift</h2><table id=\"niosh\"><thead><tr>");
    for c in NIOSH_COLUMNS {
        let _ = write!(o, "<th>{c}</th>");
    }
    o.push_str("</tr></thead><tbody>");
    let li = |v: Option<f64>| v.map_or(String::new(), |v| fixed(v, 3));
    let mut any = false;
    for (i, l) in lifts.iter().enumerate() {
        let Some(n) = &l.niosh else { continue };
        any = true;
        let r = &n.result;
        let cells = [
            (i + 1).to_string(),
            fixed(n.load_kg, 2),
            fixed(n.frequency_per_min, 2),
            fixed(r.d, 1),
            fixed(n.origin.h_m * 100.0, 1),
            fixed(n.origin.v_m * 100.0, 1),
            fixed(n.origin.a_deg, 1),
            fixed(r.origin.rwl, 2),
            li(r.origin.li),
            fixed(n.destination.h_m * 100.0, 1),
            fixed(n.destination.v_m * 100.0, 1),
            fixed(n.destination.a_deg, 1),
            fixed(r.destination.rwl, 2),
            li(r.destination.li),
            li(n.lifting_index()),
            match r.governing {
                End::Origin => "origin".into(),
                End::Destination => "destination".into(),
            },
            niosh_flags(r.origin.flags.0, r.destination.flags.0),
        ];
        o.push_str("<tr>");
        for c in cells {
            let _ = write!(o, "<td>{}</td>", esc(&c));
        }
        o.push_str("</tr>");
    }
    if !any {
        let _ = write!(
            o,
            "<tr><td class=\"l\" colspan=\"{}\">no lift with a hand load</td></tr>",
            NIOSH_COLUMNS.len()
        );
    }
    o.push_str("</tbody></table>\n");
}

/// Time at each RULA and REBA action level, as `action_levels.csv` has it.
fn levels_table(o: &mut String, t: &TimeAtLevel) {
    o.push_str("<table id=\"levels\"><thead><tr><th class=\"l\">method</th><th>action level</th><th>seconds</th><th>share</th></tr></thead><tbody>");
    for (method, level, seconds, share) in action_level_rows(t) {
        let _ = write!(
            o,
            "<tr><td class=\"l\">{method}</td><td>{}</td><td>{}</td><td>{} %</td></tr>",
            esc(&level),
            fixed(seconds, 2),
            fixed(share * 100.0, 1)
        );
    }
    o.push_str("</tbody></table>\n");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("<a href=\"x\">&'"), "&lt;a href=&quot;x&quot;&gt;&amp;&#39;");
    }
}
