//! The revised NIOSH lifting equation for one lift: every multiplier, the recommended
//! weight limit (RWL) and the lifting index (LI) at the origin and the destination.
//!
//! Sources: Waters, Putz-Anderson, Garg & Fine (1993), *Revised NIOSH equation for the
//! design and evaluation of manual lifting tasks*, Ergonomics 36(7) 749–776; and NIOSH,
//! *Applications Manual for the Revised NIOSH Lifting Equation*, DHHS (NIOSH)
//! Publication 94-110 (1994; revised 9/2021, which keeps the formulas, multipliers and
//! limits). Section numbers below are the manual's.
//!
//! - `RWL = LC · HM · VM · DM · AM · FM · CM`, `LI = load / RWL` (section 1.1, 1.3).
//! - Both unit systems of section 1.3 are implemented ([`Units`]): metric (LC 23 kg,
//!   HM = 25/H, VM = 1 − 0.003|V − 75|, DM = 0.82 + 4.5/D, cm) and US customary (LC 51 lb,
//!   HM = 10/H, VM = 1 − 0.0075|V − 30|, DM = 0.82 + 1.8/D, inches). The two are not exact
//!   conversions of each other (51 lb = 23.13 kg, 10 in = 25.4 cm), so a task is computed
//!   with the constants of the units it is given in, not converted.
//! - FM (Table 5) is interpolated linearly between the table's frequencies: the manual
//!   (section 1.3, "when the measured frequency is not a whole number, the appropriate
//!   multiplier must be interpolated", and Example 7, F = 2.4) says to. FM takes V at the
//!   origin (section 1.3.5.3), also for the RWL at the destination; CM (Table 7) takes V
//!   at the end being evaluated (as the worksheets of Examples 1 and 4 do).
//! - Each column of Table 5 ends at a maximum frequency (its last non-zero row); above it
//!   FM is 0 (section 1.3.5.4: "lifting above the maximum frequency results in a RWL of
//!   0"). Between that row and the next (a 0.00) there is no interpolation toward zero:
//!   any F above the column's last permitted frequency gives FM = 0. The manual does not
//!   say; this is our reading, the conservative one.
//! - [`Precision::Worksheet`] reproduces the manual's worked examples, which round every
//!   multiplier to two decimals and the RWL to one (chapter 3, "for these examples,
//!   multipliers are rounded to two places"), and read HM and DM from Tables 1 and 3
//!   where those print a value other than the rounded formula (US HM .46 at 22 in and
//!   .44 at 23 in; metric DM .86 at 130 cm). [`Precision::Exact`] uses the formulas
//!   unrounded (section 1.3: "each multiplier should be computed from the appropriate
//!   formula"); live scoring uses it.
//!
//! Every function here is allocation-free.

use std::fmt;

/// Unit system of a task's lengths and load (section 1.3 gives both).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    /// Lengths in cm, load in kg (LC 23 kg).
    Metric,
    /// Lengths in inches, load in lb (LC 51 lb).
    UsCustomary,
}

/// Hand-to-object coupling (section 1.3.6, Table 6); `good`, `fair`, `poor` in a
/// configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Coupling {
    Good,
    Fair,
    Poor,
}

/// Duration of continuous lifting (section 1.3.5.2): the three columns of Table 5;
/// `short`, `moderate`, `long` in a configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum WorkDuration {
    /// Short: ≤ 1 h, followed by recovery of at least 1.0 × the work time.
    #[serde(rename = "short")]
    UpTo1Hour,
    /// Moderate: > 1 h and ≤ 2 h, followed by recovery of at least 0.3 × the work time.
    #[serde(rename = "moderate")]
    UpTo2Hours,
    /// Long: > 2 h and ≤ 8 h with standard rest allowances.
    #[serde(rename = "long")]
    UpTo8Hours,
}

/// How multipliers are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    /// The formulas unrounded; FM interpolated linearly (section 1.3).
    Exact,
    /// The manual's worksheets: multipliers rounded to two decimals (half away from zero)
    /// with the printed exceptions of Tables 1 and 3, the RWL rounded to one decimal and
    /// the LI computed from that RWL (chapter 3).
    Worksheet,
}

/// Hand position at one end of a lift, in the task's [`Units`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftGeometry {
    /// Horizontal distance of the hands (load centre) from the midpoint between the inner
    /// ankle bones, cm or in (section 1.3.1.1).
    pub h: f64,
    /// Height of the hands above the floor, cm or in (section 1.3.2.1).
    pub v: f64,
    /// Asymmetry angle: the load's direction from the mid-sagittal plane, degrees, ≥ 0
    /// (section 1.3.4.1).
    pub a_deg: f64,
}

/// One lifting task (section 2.2). The travel distance is `D = |V_dest − V_origin|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftTask {
    pub units: Units,
    /// Load in the hands, kg or lb.
    pub load: f64,
    pub origin: LiftGeometry,
    pub destination: LiftGeometry,
    /// Average lifts per minute over 15 minutes (section 1.3.5.1).
    pub frequency_per_min: f64,
    pub duration: WorkDuration,
    pub coupling: Coupling,
}

/// Which end of the lift.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    Origin,
    Destination,
}

/// Which input was clamped to its minimum or put outside the equation's range (its
/// multiplier 0): a set of the bits below.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Flags(pub u16);

impl Flags {
    /// H below 25 cm (10 in): set to it, HM = 1 (section 1.3.1.2).
    pub const H_RAISED: u16 = 1 << 0;
    /// H above 63 cm (25 in): HM = 0.
    pub const H_BEYOND: u16 = 1 << 1;
    /// V above 175 cm (70 in): VM = 0 (section 1.3.2.2).
    pub const V_BEYOND: u16 = 1 << 2;
    /// D below 25 cm (10 in): set to it (section 1.3.3.2).
    pub const D_RAISED: u16 = 1 << 3;
    /// D above 175 cm (70 in): DM = 0.
    pub const D_BEYOND: u16 = 1 << 4;
    /// A above 135°: AM = 0 (section 1.3.4.2).
    pub const A_BEYOND: u16 = 1 << 5;
    /// F below 0.2 lifts/min: set to 0.2 (section 1.3.5.3).
    pub const F_RAISED: u16 = 1 << 6;
    /// F above the maximum frequency of its Table 5 column: FM = 0 (section 1.3.5.4).
    pub const F_BEYOND: u16 = 1 << 7;
    /// Any input whose multiplier is 0: the RWL is 0 and the LI undefined.
    pub const OUT_OF_RANGE: u16 =
        Self::H_BEYOND | Self::V_BEYOND | Self::D_BEYOND | Self::A_BEYOND | Self::F_BEYOND;

    pub fn has(self, bit: u16) -> bool {
        self.0 & bit != 0
    }

    /// Some multiplier is 0 (the lift is beyond the equation's range).
    pub fn out_of_range(self) -> bool {
        self.0 & Self::OUT_OF_RANGE != 0
    }
}

/// The six multipliers of one end (dimensionless, 0–1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Multipliers {
    pub hm: f64,
    pub vm: f64,
    pub dm: f64,
    pub am: f64,
    pub fm: f64,
    pub cm: f64,
}

/// RWL and LI at one end of the lift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndResult {
    pub multipliers: Multipliers,
    /// Recommended weight limit, kg or lb (the task's units).
    pub rwl: f64,
    /// Lifting index `load / RWL`; `None` when the RWL is 0 (see [`EndResult::flags`]).
    pub li: Option<f64>,
    pub flags: Flags,
}

/// The lift at both ends and the governing end (the smaller RWL, so the larger LI;
/// section 2.3: "the lower of the RWL values at the origin or destination should be
/// used"). Use the origin alone when the lift needs no significant control at the
/// destination.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiftResult {
    /// Vertical travel distance `|V_dest − V_origin|` as measured (before the 25 cm
    /// minimum), cm or in.
    pub d: f64,
    pub origin: EndResult,
    pub destination: EndResult,
    pub governing: End,
}

impl LiftResult {
    /// The governing end's result.
    pub fn governing(&self) -> &EndResult {
        match self.governing {
            End::Origin => &self.origin,
            End::Destination => &self.destination,
        }
    }
}

/// The input field a [`NioshError`] is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    Load,
    OriginH,
    OriginV,
    OriginA,
    DestinationH,
    DestinationV,
    DestinationA,
    Frequency,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::Load => "load",
            Field::OriginH => "origin.h",
            Field::OriginV => "origin.v",
            Field::OriginA => "origin.a_deg",
            Field::DestinationH => "destination.h",
            Field::DestinationV => "destination.v",
            Field::DestinationA => "destination.a_deg",
            Field::Frequency => "frequency_per_min",
        })
    }
}

/// An input the equation cannot take.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum NioshError {
    #[error("{field} is not a finite number ({})", crate::support::text::Shown(*value))]
    NotFinite { field: Field, value: f64 },
    #[error("{field} is negative ({})", crate::support::text::Shown(*value))]
    Negative { field: Field, value: f64 },
}

/// Table 5 (Frequency Multiplier Table), as printed: lifts/min, then the columns ≤ 1 h
/// V < 75 cm (30 in), ≤ 1 h V ≥ 75, ≤ 2 h V < 75, ≤ 2 h V ≥ 75, ≤ 8 h V < 75, ≤ 8 h V ≥ 75.
/// The printed "> 15" row (all 0.00) is the rule F > 15 → 0.
const FM_TABLE: [(f64, [f64; 6]); 17] = [
    (0.2, [1.00, 1.00, 0.95, 0.95, 0.85, 0.85]),
    (0.5, [0.97, 0.97, 0.92, 0.92, 0.81, 0.81]),
    (1.0, [0.94, 0.94, 0.88, 0.88, 0.75, 0.75]),
    (2.0, [0.91, 0.91, 0.84, 0.84, 0.65, 0.65]),
    (3.0, [0.88, 0.88, 0.79, 0.79, 0.55, 0.55]),
    (4.0, [0.84, 0.84, 0.72, 0.72, 0.45, 0.45]),
    (5.0, [0.80, 0.80, 0.60, 0.60, 0.35, 0.35]),
    (6.0, [0.75, 0.75, 0.50, 0.50, 0.27, 0.27]),
    (7.0, [0.70, 0.70, 0.42, 0.42, 0.22, 0.22]),
    (8.0, [0.60, 0.60, 0.35, 0.35, 0.18, 0.18]),
    (9.0, [0.52, 0.52, 0.30, 0.30, 0.00, 0.15]),
    (10.0, [0.45, 0.45, 0.26, 0.26, 0.00, 0.13]),
    (11.0, [0.41, 0.41, 0.00, 0.23, 0.00, 0.00]),
    (12.0, [0.37, 0.37, 0.00, 0.21, 0.00, 0.00]),
    (13.0, [0.00, 0.34, 0.00, 0.00, 0.00, 0.00]),
    (14.0, [0.00, 0.31, 0.00, 0.00, 0.00, 0.00]),
    (15.0, [0.00, 0.28, 0.00, 0.00, 0.00, 0.00]),
];

/// Least frequency of Table 5, lifts/min (section 1.3.5.3).
pub const MIN_FREQUENCY_PER_MIN: f64 = 0.2;

/// FM from Table 5 (section 1.3.5), interpolated linearly in F; `v_high`: V at the origin
/// ≥ 75 cm (30 in). Returns FM and [`Flags::F_RAISED`] / [`Flags::F_BEYOND`]. F must be
/// finite and ≥ 0.
pub fn frequency_multiplier(frequency_per_min: f64, duration: WorkDuration, v_high: bool) -> (f64, u16) {
    let col = match duration {
        WorkDuration::UpTo1Hour => 0,
        WorkDuration::UpTo2Hours => 2,
        WorkDuration::UpTo8Hours => 4,
    } + usize::from(v_high);
    let mut flags = 0;
    let mut f = frequency_per_min;
    if f < MIN_FREQUENCY_PER_MIN {
        f = MIN_FREQUENCY_PER_MIN;
        flags |= Flags::F_RAISED;
    }
    // The column's maximum frequency: its last non-zero row.
    let last = FM_TABLE.iter().rposition(|(_, row)| row[col] > 0.0).unwrap_or(0);
    if f > FM_TABLE[last].0 {
        return (0.0, flags | Flags::F_BEYOND);
    }
    let mut k = 0;
    while k < last && FM_TABLE[k + 1].0 < f {
        k += 1;
    }
    let (f0, r0) = FM_TABLE[k];
    if k == last || f <= f0 {
        return (r0[col], flags);
    }
    let (f1, r1) = FM_TABLE[k + 1];
    if f >= f1 {
        return (r1[col], flags);
    }
    let t = (f - f0) / (f1 - f0);
    (r0[col] + t * (r1[col] - r0[col]), flags)
}

/// CM from Table 7 (section 1.3.6); `v_high`: V ≥ 75 cm (30 in) at the end evaluated.
pub fn coupling_multiplier(coupling: Coupling, v_high: bool) -> f64 {
    match (coupling, v_high) {
        (Coupling::Good, _) => 1.00,
        (Coupling::Fair, false) => 0.95,
        (Coupling::Fair, true) => 1.00,
        (Coupling::Poor, _) => 0.90,
    }
}

/// The constants of section 1.3 in one unit system.
struct Constants {
    lc: f64,
    h_min: f64,
    h_max: f64,
    v_opt: f64,
    vm_slope: f64,
    v_max: f64,
    d_min: f64,
    d_max: f64,
    dm_num: f64,
}

const METRIC: Constants = Constants {
    lc: 23.0,
    h_min: 25.0,
    h_max: 63.0,
    v_opt: 75.0,
    vm_slope: 0.003,
    v_max: 175.0,
    d_min: 25.0,
    d_max: 175.0,
    dm_num: 4.5,
};

const US: Constants = Constants {
    lc: 51.0,
    h_min: 10.0,
    h_max: 25.0,
    v_opt: 30.0,
    vm_slope: 0.0075,
    v_max: 70.0,
    d_min: 10.0,
    d_max: 70.0,
    dm_num: 1.8,
};

/// Largest asymmetry angle of the equation, degrees (section 1.3.4.2).
pub const MAX_ASYMMETRY_DEG: f64 = 135.0;

/// Rounds half away from zero to `10^-places` (the worksheets' rounding); the small bias
/// makes printed halves such as 0.925 (VM at 20 in) round up despite binary error.
fn round_to(x: f64, places: i32) -> f64 {
    let s = 10f64.powi(places);
    ((x * s) + 1e-9).round() / s
}

fn check(field: Field, value: f64) -> Result<f64, NioshError> {
    if !value.is_finite() {
        Err(NioshError::NotFinite { field, value })
    } else if value < 0.0 {
        Err(NioshError::Negative { field, value })
    } else {
        Ok(value)
    }
}

/// Evaluates the equation at both ends of `task` (sections 1.3 and 2.3). Errors name the
/// first non-finite or negative input; values beyond the equation's range are not errors
/// but give a multiplier of 0 and a flag.
pub fn evaluate(task: &LiftTask, precision: Precision) -> Result<LiftResult, NioshError> {
    let load = check(Field::Load, task.load)?;
    let o = LiftGeometry {
        h: check(Field::OriginH, task.origin.h)?,
        v: check(Field::OriginV, task.origin.v)?,
        a_deg: check(Field::OriginA, task.origin.a_deg)?,
    };
    let d = LiftGeometry {
        h: check(Field::DestinationH, task.destination.h)?,
        v: check(Field::DestinationV, task.destination.v)?,
        a_deg: check(Field::DestinationA, task.destination.a_deg)?,
    };
    let f = check(Field::Frequency, task.frequency_per_min)?;
    let c = match task.units {
        Units::Metric => &METRIC,
        Units::UsCustomary => &US,
    };
    let travel = (d.v - o.v).abs();
    let fm = frequency_multiplier(f, task.duration, o.v >= c.v_opt);
    let origin = end(task, c, precision, load, &o, travel, fm);
    let destination = end(task, c, precision, load, &d, travel, fm);
    let governing = if destination.rwl < origin.rwl {
        End::Destination
    } else {
        End::Origin
    };
    Ok(LiftResult {
        d: travel,
        origin,
        destination,
        governing,
    })
}

fn end(
    task: &LiftTask,
    c: &Constants,
    precision: Precision,
    load: f64,
    g: &LiftGeometry,
    travel: f64,
    (fm, f_flags): (f64, u16),
) -> EndResult {
    let mut flags = f_flags;
    let worksheet = precision == Precision::Worksheet;
    let metric = task.units == Units::Metric;

    let hm = if g.h > c.h_max {
        flags |= Flags::H_BEYOND;
        0.0
    } else if g.h <= c.h_min {
        if g.h < c.h_min {
            flags |= Flags::H_RAISED;
        }
        1.0
    } else if worksheet && !metric && g.h == 22.0 {
        0.46 // Table 1 (US) as printed; 10/22 rounds to .45
    } else if worksheet && !metric && g.h == 23.0 {
        0.44 // Table 1 (US) as printed; 10/23 rounds to .43
    } else {
        c.h_min / g.h
    };

    let vm = if g.v > c.v_max {
        flags |= Flags::V_BEYOND;
        0.0
    } else {
        1.0 - c.vm_slope * (g.v - c.v_opt).abs()
    };

    let dm = if travel > c.d_max {
        flags |= Flags::D_BEYOND;
        0.0
    } else if travel <= c.d_min {
        if travel < c.d_min {
            flags |= Flags::D_RAISED;
        }
        1.0
    } else if worksheet && metric && travel == 130.0 {
        0.86 // Table 3 (metric) as printed; 0.82 + 4.5/130 rounds to .85
    } else {
        0.82 + c.dm_num / travel
    };

    let am = if g.a_deg > MAX_ASYMMETRY_DEG {
        flags |= Flags::A_BEYOND;
        0.0
    } else {
        1.0 - 0.0032 * g.a_deg
    };

    let cm = coupling_multiplier(task.coupling, g.v >= c.v_opt);
    let mut m = Multipliers {
        hm,
        vm,
        dm,
        am,
        fm,
        cm,
    };
    if worksheet {
        m.hm = round_to(m.hm, 2);
        m.vm = round_to(m.vm, 2);
        m.dm = round_to(m.dm, 2);
        m.am = round_to(m.am, 2);
        m.fm = round_to(m.fm, 2);
    }
    let mut rwl = c.lc * m.hm * m.vm * m.dm * m.am * m.fm * m.cm;
    if worksheet {
        rwl = round_to(rwl, 1);
    }
    let li = (rwl > 0.0).then(|| load / rwl);
    EndResult {
        multipliers: m,
        rwl,
        li,
        flags: Flags(flags),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x` printed with `places` decimals, as the manual prints it.
    fn printed(x: f64, places: i32) -> f64 {
        round_to(x, places)
    }

    fn assert_printed(what: &str, got: f64, expected: f64, places: i32) {
        assert!(
            (printed(got, places) - expected).abs() < 1e-9,
            "{what}: got {got} (printed {}), the manual prints {expected}",
            printed(got, places)
        );
    }

    fn multipliers(r: &EndResult) -> [f64; 6] {
        let m = r.multipliers;
        [m.hm, m.vm, m.dm, m.am, m.fm, m.cm]
    }

    /// Table 5 of the Applications Manual, transcribed separately from the implementation:
    /// frequency, then ≤1 h (V<30 in, V≥30), ≤2 h (V<30, V≥30), ≤8 h (V<30, V≥30).
    const PUBLISHED_TABLE_5: [(f64, [f64; 6]); 18] = [
        (0.2, [1.00, 1.00, 0.95, 0.95, 0.85, 0.85]),
        (0.5, [0.97, 0.97, 0.92, 0.92, 0.81, 0.81]),
        (1.0, [0.94, 0.94, 0.88, 0.88, 0.75, 0.75]),
        (2.0, [0.91, 0.91, 0.84, 0.84, 0.65, 0.65]),
        (3.0, [0.88, 0.88, 0.79, 0.79, 0.55, 0.55]),
        (4.0, [0.84, 0.84, 0.72, 0.72, 0.45, 0.45]),
        (5.0, [0.80, 0.80, 0.60, 0.60, 0.35, 0.35]),
        (6.0, [0.75, 0.75, 0.50, 0.50, 0.27, 0.27]),
        (7.0, [0.70, 0.70, 0.42, 0.42, 0.22, 0.22]),
        (8.0, [0.60, 0.60, 0.35, 0.35, 0.18, 0.18]),
        (9.0, [0.52, 0.52, 0.30, 0.30, 0.00, 0.15]),
        (10.0, [0.45, 0.45, 0.26, 0.26, 0.00, 0.13]),
        (11.0, [0.41, 0.41, 0.00, 0.23, 0.00, 0.00]),
        (12.0, [0.37, 0.37, 0.00, 0.21, 0.00, 0.00]),
        (13.0, [0.00, 0.34, 0.00, 0.00, 0.00, 0.00]),
        (14.0, [0.00, 0.31, 0.00, 0.00, 0.00, 0.00]),
        (15.0, [0.00, 0.28, 0.00, 0.00, 0.00, 0.00]),
        // The printed "> 15" row.
        (15.5, [0.00, 0.00, 0.00, 0.00, 0.00, 0.00]),
    ];

    const DURATIONS: [WorkDuration; 3] = [
        WorkDuration::UpTo1Hour,
        WorkDuration::UpTo2Hours,
        WorkDuration::UpTo8Hours,
    ];

    #[test]
    fn table_5_frequency_multiplier_cell_by_cell() {
        let mut cells = 0;
        for (f, row) in PUBLISHED_TABLE_5 {
            for (col, expected) in row.iter().enumerate() {
                let (fm, flags) = frequency_multiplier(f, DURATIONS[col / 2], col % 2 == 1);
                assert_eq!(fm, *expected, "F {f}, column {col}");
                assert_eq!(
                    flags & Flags::F_BEYOND != 0,
                    *expected == 0.0,
                    "F {f}, column {col}"
                );
                cells += 1;
            }
        }
        assert_eq!(cells, 108);
        // "For lifting less frequently than once per 5 minutes, set F = .2 lifts/minute."
        for (col, expected) in PUBLISHED_TABLE_5[0].1.iter().enumerate() {
            let (fm, flags) = frequency_multiplier(0.05, DURATIONS[col / 2], col % 2 == 1);
            assert_eq!((fm, flags), (*expected, Flags::F_RAISED));
        }
    }

    #[test]
    fn table_7_coupling_multiplier_cell_by_cell() {
        // Table 7: coupling type, V < 30 in (75 cm), V ≥ 30 in (75 cm).
        let published = [
            (Coupling::Good, 1.00, 1.00),
            (Coupling::Fair, 0.95, 1.00),
            (Coupling::Poor, 0.90, 0.90),
        ];
        for (c, low, high) in published {
            assert_eq!(coupling_multiplier(c, false), low, "{c:?} V < 75 cm");
            assert_eq!(coupling_multiplier(c, true), high, "{c:?} V ≥ 75 cm");
        }
    }

    #[test]
    fn frequency_is_interpolated_between_rows() {
        // Section 1.3 and Example 7 (F = 2.4 between the rows for 2 and 3 lifts/min).
        let (fm, flags) = frequency_multiplier(2.4, WorkDuration::UpTo1Hour, false);
        assert!((fm - (0.91 + 0.4 * (0.88 - 0.91))).abs() < 1e-12);
        assert_eq!(flags, 0);
        let (fm, _) = frequency_multiplier(0.35, WorkDuration::UpTo8Hours, true);
        assert!((fm - 0.83).abs() < 1e-12);
        // Past the column's last permitted frequency: 0, flagged (no ramp toward the 0.00).
        assert_eq!(
            frequency_multiplier(12.5, WorkDuration::UpTo1Hour, false),
            (0.0, Flags::F_BEYOND)
        );
        assert_eq!(
            frequency_multiplier(8.5, WorkDuration::UpTo8Hours, false),
            (0.0, Flags::F_BEYOND)
        );
        let (fm, _) = frequency_multiplier(9.5, WorkDuration::UpTo8Hours, true);
        assert!((fm - 0.14).abs() < 1e-12);
        assert_eq!(frequency_multiplier(15.01, WorkDuration::UpTo1Hour, true).0, 0.0);
    }

    fn example_1(h_origin: f64, h_destination: f64, coupling: Coupling) -> LiftTask {
        LiftTask {
            units: Units::UsCustomary,
            load: 44.0,
            origin: LiftGeometry {
                h: h_origin,
                v: 15.0,
                a_deg: 0.0,
            },
            destination: LiftGeometry {
                h: h_destination,
                v: 63.0,
                a_deg: 0.0,
            },
            frequency_per_min: 0.1,
            duration: WorkDuration::UpTo1Hour,
            coupling,
        }
    }

    /// Applications Manual, Example 1, "Loading Punch Press Stock" (section 3.2.1,
    /// worksheet Figure 6): 44 lb, H 23 in, V 15 in → 63 in (D 48), A 0°, F < 0.2
    /// lifts/min, ≤ 1 h, fair coupling. Printed: origin 51 × .44 × .89 × .86 × 1.0 × 1.0 ×
    /// .95 = 16.3 lb, LI 2.7; destination 51 × .44 × .75 × .86 × 1.0 × 1.0 × 1.0 = 14.5 lb,
    /// LI 3.0; the destination governs.
    #[test]
    fn example_1_loading_punch_press_stock() {
        let r = evaluate(&example_1(23.0, 23.0, Coupling::Fair), Precision::Worksheet).unwrap();
        assert_eq!(r.d, 48.0);
        assert_eq!(multipliers(&r.origin), [0.44, 0.89, 0.86, 1.0, 1.0, 0.95]);
        assert_eq!(multipliers(&r.destination), [0.44, 0.75, 0.86, 1.0, 1.0, 1.0]);
        assert_printed("origin RWL", r.origin.rwl, 16.3, 1);
        assert_printed("origin LI", r.origin.li.unwrap(), 2.7, 1);
        assert_printed("destination RWL", r.destination.rwl, 14.5, 1);
        assert_printed("destination LI", r.destination.li.unwrap(), 3.0, 1);
        assert_eq!(r.governing, End::Destination);
        assert_eq!(r.origin.flags, Flags(Flags::F_RAISED));
        // Exact formulas: HM 10/23 = 0.435 instead of the table's .44.
        let e = evaluate(&example_1(23.0, 23.0, Coupling::Fair), Precision::Exact).unwrap();
        assert!((e.origin.rwl - 16.03).abs() < 0.01, "{}", e.origin.rwl);
        assert!((e.destination.rwl - 14.31).abs() < 0.01, "{}", e.destination.rwl);
    }

    /// Example 1's redesigned job (worksheet Figure 7): the load brought close (H 10 in at
    /// the origin, 12 in at the destination), coupling poor. Printed: origin 51 × 1.0 ×
    /// .89 × .86 × 1.0 × 1.0 × .90 = 35.1 lb, LI 1.3; destination 51 × .83 × .75 × .86 ×
    /// 1.0 × 1.0 × .90 = 24.6 lb, LI 1.8.
    #[test]
    fn example_1_loading_punch_press_stock_redesigned() {
        let r = evaluate(&example_1(10.0, 12.0, Coupling::Poor), Precision::Worksheet).unwrap();
        assert_eq!(multipliers(&r.origin), [1.0, 0.89, 0.86, 1.0, 1.0, 0.90]);
        assert_eq!(multipliers(&r.destination), [0.83, 0.75, 0.86, 1.0, 1.0, 0.90]);
        assert_printed("origin RWL", r.origin.rwl, 35.1, 1);
        assert_printed("origin LI", r.origin.li.unwrap(), 1.3, 1);
        assert_printed("destination RWL", r.destination.rwl, 24.6, 1);
        assert_printed("destination LI", r.destination.li.unwrap(), 1.8, 1);
        assert_eq!(r.governing, End::Destination);
    }

    /// Applications Manual, Example 2, "Loading Supply Rolls" (section 3.2.2, worksheet
    /// Figure 9): 35 lb, H 15 in → 20 in, V 27 in → 10 in (a lowering, D 17), A 0°,
    /// F < 0.2 lifts/min, ≤ 1 h, poor coupling. Printed RWL 28.0 lb (origin) and 18.1 lb
    /// (destination); LI 1.25 (35/28.0) and 1.9.
    #[test]
    fn example_2_loading_supply_rolls() {
        let task = LiftTask {
            units: Units::UsCustomary,
            load: 35.0,
            origin: LiftGeometry {
                h: 15.0,
                v: 27.0,
                a_deg: 0.0,
            },
            destination: LiftGeometry {
                h: 20.0,
                v: 10.0,
                a_deg: 0.0,
            },
            frequency_per_min: 0.2,
            duration: WorkDuration::UpTo1Hour,
            coupling: Coupling::Poor,
        };
        let r = evaluate(&task, Precision::Worksheet).unwrap();
        assert_eq!(r.d, 17.0);
        assert_eq!(multipliers(&r.origin), [0.67, 0.98, 0.93, 1.0, 1.0, 0.90]);
        assert_eq!(multipliers(&r.destination), [0.50, 0.85, 0.93, 1.0, 1.0, 0.90]);
        assert_printed("origin RWL", r.origin.rwl, 28.0, 1);
        assert_printed("origin LI", r.origin.li.unwrap(), 1.25, 2);
        assert_printed("destination RWL", r.destination.rwl, 18.1, 1);
        assert_printed("destination LI", r.destination.li.unwrap(), 1.9, 1);
        assert_eq!(r.governing, End::Destination);
    }

    fn metric(load: f64, o: (f64, f64, f64), d: (f64, f64, f64), f: f64) -> LiftTask {
        LiftTask {
            units: Units::Metric,
            load,
            origin: LiftGeometry {
                h: o.0,
                v: o.1,
                a_deg: o.2,
            },
            destination: LiftGeometry {
                h: d.0,
                v: d.1,
                a_deg: d.2,
            },
            frequency_per_min: f,
            duration: WorkDuration::UpTo8Hours,
            coupling: Coupling::Fair,
        }
    }

    #[test]
    fn metric_formulas_and_the_ideal_lift() {
        // The ideal lift: H 25, V 75, D ≤ 25, A 0, F ≤ 0.2 at ≤ 1 h, good coupling → 23 kg.
        let mut t = metric(23.0, (25.0, 75.0, 0.0), (25.0, 95.0, 0.0), 0.2);
        t.duration = WorkDuration::UpTo1Hour;
        t.coupling = Coupling::Good;
        let r = evaluate(&t, Precision::Exact).unwrap();
        assert_eq!(r.origin.rwl, 23.0);
        assert_eq!(r.origin.li, Some(1.0));
        assert_eq!(r.origin.flags, Flags(Flags::D_RAISED));
        // Each formula of section 1.3 at one interior point.
        let r = evaluate(
            &metric(10.0, (40.0, 30.0, 60.0), (50.0, 130.0, 30.0), 3.0),
            Precision::Exact,
        )
        .unwrap();
        let o = r.origin.multipliers;
        assert!((o.hm - 25.0 / 40.0).abs() < 1e-12);
        assert!((o.vm - (1.0 - 0.003 * 45.0)).abs() < 1e-12);
        assert!((o.dm - (0.82 + 4.5 / 100.0)).abs() < 1e-12);
        assert!((o.am - (1.0 - 0.0032 * 60.0)).abs() < 1e-12);
        assert_eq!((o.fm, o.cm), (0.55, 0.95));
        let d = r.destination.multipliers;
        // FM from V at the origin (< 75 cm) also at the destination; CM from V there.
        assert_eq!((d.fm, d.cm), (0.55, 1.0));
        let rwl = 23.0 * o.hm * o.vm * o.dm * o.am * o.fm * o.cm;
        assert!((r.origin.rwl - rwl).abs() < 1e-12);
        assert!((r.origin.li.unwrap() - 10.0 / rwl).abs() < 1e-12);
    }

    #[test]
    fn limits_clamp_or_zero_and_flag() {
        // H 20 → 25 (HM 1), D 10 → 25 (DM 1), F 0.1 → 0.2.
        let r = evaluate(
            &metric(5.0, (20.0, 70.0, 0.0), (20.0, 80.0, 0.0), 0.1),
            Precision::Exact,
        )
        .unwrap();
        assert_eq!((r.origin.multipliers.hm, r.origin.multipliers.dm), (1.0, 1.0));
        assert_eq!(
            r.origin.flags,
            Flags(Flags::H_RAISED | Flags::D_RAISED | Flags::F_RAISED)
        );
        assert!(!r.origin.flags.out_of_range());
        // H 64 cm, V 176 cm, D 176 cm, A 136°: each multiplier 0, RWL 0, LI undefined.
        let cases = [
            ((64.0, 50.0, 0.0), (30.0, 60.0, 0.0), Flags::H_BEYOND),
            ((30.0, 176.0, 0.0), (30.0, 170.0, 0.0), Flags::V_BEYOND),
            ((30.0, 0.0, 0.0), (30.0, 176.0, 0.0), Flags::D_BEYOND),
            ((30.0, 50.0, 136.0), (30.0, 60.0, 0.0), Flags::A_BEYOND),
        ];
        for (o, d, bit) in cases {
            let r = evaluate(&metric(5.0, o, d, 1.0), Precision::Exact).unwrap();
            assert_eq!(r.origin.rwl, 0.0, "{bit:#x}");
            assert_eq!(r.origin.li, None);
            assert!(
                r.origin.flags.has(bit) && r.origin.flags.out_of_range(),
                "{bit:#x}"
            );
            assert_eq!(r.governing, End::Origin);
        }
        // At the limits themselves the multipliers are still defined.
        let r = evaluate(
            &metric(5.0, (63.0, 175.0, 135.0), (63.0, 0.0, 135.0), 1.0),
            Precision::Exact,
        )
        .unwrap();
        assert!(r.origin.rwl > 0.0 && !r.origin.flags.out_of_range());
        // F beyond 15 lifts/min.
        let r = evaluate(
            &metric(5.0, (30.0, 80.0, 0.0), (30.0, 90.0, 0.0), 16.0),
            Precision::Exact,
        )
        .unwrap();
        assert!(r.origin.flags.has(Flags::F_BEYOND) && r.origin.li.is_none());
    }

    #[test]
    fn us_limits() {
        let t = LiftTask {
            units: Units::UsCustomary,
            load: 20.0,
            origin: LiftGeometry {
                h: 26.0,
                v: 71.0,
                a_deg: 0.0,
            },
            destination: LiftGeometry {
                h: 8.0,
                v: 0.0,
                a_deg: 0.0,
            },
            frequency_per_min: 1.0,
            duration: WorkDuration::UpTo2Hours,
            coupling: Coupling::Good,
        };
        let r = evaluate(&t, Precision::Exact).unwrap();
        assert!(r.origin.flags.has(Flags::H_BEYOND) && r.origin.flags.has(Flags::V_BEYOND));
        assert!(r.destination.flags.has(Flags::H_RAISED));
        assert!(r.destination.flags.has(Flags::D_BEYOND)); // D 71 in > 70 in
        assert_eq!(r.destination.multipliers.vm, 1.0 - 0.0075 * 30.0);
    }

    #[test]
    fn bad_inputs_are_errors_naming_the_field() {
        let good = metric(5.0, (30.0, 50.0, 0.0), (30.0, 60.0, 0.0), 1.0);
        let mut cases: [(LiftTask, Field); 8] = [(good, Field::Load); 8];
        cases[0].0.load = f64::NAN;
        cases[1].0.origin.h = -1.0;
        cases[1].1 = Field::OriginH;
        cases[2].0.origin.v = f64::INFINITY;
        cases[2].1 = Field::OriginV;
        cases[3].0.origin.a_deg = -10.0;
        cases[3].1 = Field::OriginA;
        cases[4].0.destination.h = f64::NAN;
        cases[4].1 = Field::DestinationH;
        cases[5].0.destination.v = -0.5;
        cases[5].1 = Field::DestinationV;
        cases[6].0.destination.a_deg = f64::NEG_INFINITY;
        cases[6].1 = Field::DestinationA;
        cases[7].0.frequency_per_min = -2.0;
        cases[7].1 = Field::Frequency;
        for (task, field) in cases {
            let err = evaluate(&task, Precision::Exact).unwrap_err();
            let named = match err {
                NioshError::NotFinite { field, .. } | NioshError::Negative { field, .. } => field,
            };
            assert_eq!(named, field, "{err}");
            assert!(err.to_string().starts_with(&field.to_string()), "{err}");
        }
        // Huge but finite values are beyond the range, not errors.
        let mut huge = good;
        huge.origin.h = 1e308;
        huge.frequency_per_min = 1e308;
        let r = evaluate(&huge, Precision::Exact).unwrap();
        assert!(r.origin.flags.has(Flags::H_BEYOND | Flags::F_BEYOND));
    }

    #[test]
    fn worksheet_rounding_rounds_halves_up() {
        // VM at V = 20 in is 0.925 exactly: Table 2 prints .93.
        let t = LiftTask {
            units: Units::UsCustomary,
            load: 10.0,
            origin: LiftGeometry {
                h: 10.0,
                v: 20.0,
                a_deg: 0.0,
            },
            destination: LiftGeometry {
                h: 10.0,
                v: 40.0,
                a_deg: 0.0,
            },
            frequency_per_min: 0.2,
            duration: WorkDuration::UpTo1Hour,
            coupling: Coupling::Good,
        };
        let r = evaluate(&t, Precision::Worksheet).unwrap();
        assert_eq!(r.origin.multipliers.vm, 0.93);
        // Table 3 (metric) prints DM .86 at D = 130 cm.
        let r = evaluate(
            &metric(5.0, (30.0, 20.0, 0.0), (30.0, 150.0, 0.0), 1.0),
            Precision::Worksheet,
        )
        .unwrap();
        assert_eq!(r.origin.multipliers.dm, 0.86);
    }
}
