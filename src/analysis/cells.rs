//! Cells the tables of an analysis and its report both show, formatted once.

use crate::pipeline::ergonomics::TimeAtLevel;

/// The rows of `action_levels.csv`: method, action level (or `not_measured`), seconds
/// and share of the method's scored time.
pub(crate) fn action_level_rows(t: &TimeAtLevel) -> Vec<(&'static str, String, f64, f64)> {
    let total = |v: &[f64], nm: f64| v.iter().sum::<f64>() + nm;
    let (rula, reba) = (
        total(&t.rula_s, t.rula_not_measured_s),
        total(&t.reba_s, t.reba_not_measured_s),
    );
    let share = |v: f64, total: f64| if total > 0.0 { v / total } else { 0.0 };
    (1..=4)
        .map(|l| {
            (
                "rula",
                l.to_string(),
                t.rula_s[l - 1],
                share(t.rula_s[l - 1], rula),
            )
        })
        .chain([(
            "rula",
            "not_measured".to_string(),
            t.rula_not_measured_s,
            share(t.rula_not_measured_s, rula),
        )])
        .chain((0..=4).map(|l| ("reba", l.to_string(), t.reba_s[l], share(t.reba_s[l], reba))))
        .chain([(
            "reba",
            "not_measured".to_string(),
            t.reba_not_measured_s,
            share(t.reba_not_measured_s, reba),
        )])
        .collect()
}

/// The NIOSH flags of both ends as text: `origin:H<25 destination:H>63`.
pub(crate) fn niosh_flags(origin: u16, destination: u16) -> String {
    use crate::scores::niosh::Flags;
    const NAMES: [(u16, &str); 8] = [
        (Flags::H_RAISED, "H<25"),
        (Flags::H_BEYOND, "H>63"),
        (Flags::V_BEYOND, "V>175"),
        (Flags::D_RAISED, "D<25"),
        (Flags::D_BEYOND, "D>175"),
        (Flags::A_BEYOND, "A>135"),
        (Flags::F_RAISED, "F<0.2"),
        (Flags::F_BEYOND, "F>max"),
    ];
    let mut out = Vec::new();
    for (end, bits) in [("origin", origin), ("destination", destination)] {
        out.extend(
            NAMES
                .iter()
                .filter(|(b, _)| bits & b != 0)
                .map(|(_, n)| format!("{end}:{n}")),
        );
    }
    out.join(" ")
}
