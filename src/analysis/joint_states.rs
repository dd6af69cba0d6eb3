//! Offline inverse dynamics over recorded joint states (CSV in, CSV out).
//!
//! Input: a header row, then one row per sample. Columns: `time` (s), then
//! `q_<frame>`, `qd_<frame>`, `qdd_<frame>` for every variable frame (rad, rad/s,
//! rad/s^2); optional `a0_x,a0_y,a0_z` (frame-0 linear acceleration minus gravity,
//! frame-0 coordinates, m/s^2; default `0, 9.81, 0`: a flat right foot at rest),
//! `w0_*` (rad/s) and `wd0_*` (rad/s^2), base angular velocity and acceleration in
//! frame 0 (default 0), and `load_kg`, the mass in the hands (default: `--load-kg`).
//! Output: `time`, then `f<i>_x,f<i>_y,f<i>_z,n<i>_x,n<i>_y,n<i>_z` for every variable
//! frame i (N, N m, in frame i; the load link i receives from its parent), then the
//! model's named outputs `<joint>_<component>` (N m).
//!
//! Every input value must be finite and within its [`Bound`] ([`ANGLE`], [`RATE`],
//! [`ACCELERATION`], [`BASE_ACCELERATION`], [`BASE_RATE`], [`BASE_ANGULAR_ACCELERATION`],
//! [`LOAD`]); a row with a value outside is skipped and reported with its line, column
//! and value, the other rows are written, and [`BatchReport::skipped`] lists it. No
//! output cell is ever non-finite: within the bounds every model that passes
//! [`crate::model::ranges`] gives finite loads, and a row whose result is not finite
//! anyway is skipped and reported the same way.

use std::f64::consts::PI;
use std::io::{Read, Write};

use crate::dynamics::{rnea, BaseMotion, Data, State};
use crate::interchange::{MAX_FREE_ACC_M_S2, MAX_HAND_LOAD_KG, MAX_RATE_RAD_S};
use crate::model::Model;
use crate::support::files::{excerpt, LineReader, ReadError};
use crate::support::table::TableWriter;
use crate::support::text::Shown;

/// The range of one input quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
    /// What lies within it, e.g. "a joint angle within ±4π rad".
    pub within: &'static str,
}

impl Bound {
    pub fn contains(&self, v: f64) -> bool {
        (self.min..=self.max).contains(&v)
    }
}

/// Joint angles, rad: no anatomical joint turns half a turn, and unwrapped angles may
/// gather a whole turn where a decomposition wraps; beyond two turns either way the
/// data is corrupt.
pub const ANGLE: Bound = Bound {
    min: -4.0 * PI,
    max: 4.0 * PI,
    unit: "rad",
    within: "a joint angle within ±4π rad",
};

/// Joint rates, rad/s: the fastest human joint rotation measured, shoulder internal
/// rotation in baseball pitching, reaches about 7 000 °/s ≈ 125 rad/s (Fleisig et al.
/// 1995, Am. J. Sports Med. 23(2):233-239); a joint's rate is the difference of its
/// two segments', each at most the 100 rad/s an IMU table may give.
pub const RATE: Bound = Bound {
    min: -2.0 * MAX_RATE_RAD_S,
    max: 2.0 * MAX_RATE_RAD_S,
    unit: "rad/s",
    within: "a joint rate within ±200 rad/s",
};

/// Joint accelerations, rad/s^2: the fastest rate above reached within 1.25 ms from
/// rest; throwing takes tens of milliseconds to reach it.
pub const ACCELERATION: Bound = Bound {
    min: -1e5,
    max: 1e5,
    unit: "rad/s^2",
    within: "a joint acceleration within ±1e5 rad/s^2",
};

/// Components of frame 0's acceleration minus gravity, m/s^2: the free acceleration an
/// IMU table may give.
pub const BASE_ACCELERATION: Bound = Bound {
    min: -MAX_FREE_ACC_M_S2,
    max: MAX_FREE_ACC_M_S2,
    unit: "m/s^2",
    within: "a base acceleration component within ±2000 m/s^2",
};

/// Components of frame 0's angular velocity, rad/s: a segment's rate an IMU table may
/// give.
pub const BASE_RATE: Bound = Bound {
    min: -MAX_RATE_RAD_S,
    max: MAX_RATE_RAD_S,
    unit: "rad/s",
    within: "a base angular velocity component within ±100 rad/s",
};

/// Components of frame 0's angular acceleration, rad/s^2, as for the joints.
pub const BASE_ANGULAR_ACCELERATION: Bound = Bound {
    within: "a base angular acceleration component within ±1e5 rad/s^2",
    ..ACCELERATION
};

/// The mass in the hands, kg, as an IMU table's `hand_load_kg`.
pub const LOAD: Bound = Bound {
    min: 0.0,
    max: MAX_HAND_LOAD_KG,
    unit: "kg",
    within: "a hand load within 0-500 kg",
};

/// What one input column feeds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Column {
    Time,
    Q(usize),
    Qd(usize),
    Qdd(usize),
    BaseAcc(usize),
    BaseVel(usize),
    BaseAngAcc(usize),
    Load,
}

impl Column {
    fn bound(self) -> Option<&'static Bound> {
        match self {
            Column::Time => None,
            Column::Q(_) => Some(&ANGLE),
            Column::Qd(_) => Some(&RATE),
            Column::Qdd(_) => Some(&ACCELERATION),
            Column::BaseAcc(_) => Some(&BASE_ACCELERATION),
            Column::BaseVel(_) => Some(&BASE_RATE),
            Column::BaseAngAcc(_) => Some(&BASE_ANGULAR_ACCELERATION),
            Column::Load => Some(&LOAD),
        }
    }
}

/// A fatal problem with the input as a whole.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("{file}: header: {message}")]
    Header { file: String, message: String },
    #[error("{file}: {source}")]
    Csv { file: String, source: csv::Error },
    /// The input could not be read, or its header line is too long.
    #[error(transparent)]
    Input(#[from] ReadError),
    #[error("writing output: {0}")]
    Write(#[from] std::io::Error),
    #[error("default hand load {value} kg is not {}", LOAD.within)]
    DefaultLoad { value: Shown },
}

/// A row that was skipped, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct RowError {
    /// 1-based line in the input file.
    pub line: u64,
    /// The input column (the output column for [`RowProblem::NonFiniteResult`]);
    /// empty when the row as a whole is wrong.
    pub column: String,
    pub problem: RowProblem,
}

/// What is wrong with a row.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RowProblem {
    #[error("{0}")]
    Csv(String),
    #[error("{got} fields, the header has {expected}")]
    FieldCount { got: usize, expected: usize },
    #[error("`{text}` is not a number")]
    NotANumber { text: String },
    #[error("`{text}` is not finite")]
    NotFinite { text: String },
    #[error("{text} {} is not {}", bound.unit, bound.within)]
    OutOfRange { text: String, bound: Bound },
    #[error("the result {value} is not finite")]
    NonFiniteResult { value: f64 },
}

/// Checks a default hand load (kg) against [`LOAD`].
pub fn check_default_load(kg: f64) -> Result<(), BatchError> {
    if kg.is_finite() && LOAD.contains(kg) {
        Ok(())
    } else {
        Err(BatchError::DefaultLoad { value: Shown(kg) })
    }
}

/// What a batch run did.
#[derive(Debug, Default)]
pub struct BatchReport {
    pub rows_written: usize,
    pub skipped: Vec<RowError>,
    /// A line too long to be a row ([`crate::support::files::MAX_LINE_BYTES`]): reading stopped
    /// there, the rows before it were written.
    pub stopped: Option<ReadError>,
}

fn parse_header(model: &Model, header: &csv::StringRecord, file: &str) -> Result<Vec<Column>, BatchError> {
    let err = |message: String| BatchError::Header {
        file: file.to_string(),
        message,
    };
    let axis = |s: &str| match s {
        "x" => Some(0),
        "y" => Some(1),
        "z" => Some(2),
        _ => None,
    };
    let mut columns = Vec::with_capacity(header.len());
    for (pos, name) in header.iter().enumerate() {
        let name = name.trim();
        let frame_var = |prefix: &str| -> Option<usize> {
            name.strip_prefix(prefix)?
                .parse::<usize>()
                .ok()
                .and_then(|f| model.q_index_of_frame(f))
        };
        let col = if name == "time" {
            Some(Column::Time)
        } else if name == "load_kg" {
            Some(Column::Load)
        } else if let Some(k) = frame_var("qdd_") {
            Some(Column::Qdd(k))
        } else if let Some(k) = frame_var("qd_") {
            Some(Column::Qd(k))
        } else if let Some(k) = frame_var("q_") {
            Some(Column::Q(k))
        } else if let Some(a) = name.strip_prefix("a0_").and_then(axis) {
            Some(Column::BaseAcc(a))
        } else if let Some(a) = name.strip_prefix("wd0_").and_then(axis) {
            Some(Column::BaseAngAcc(a))
        } else {
            name.strip_prefix("w0_").and_then(axis).map(Column::BaseVel)
        };
        let known = "time, q_/qd_/qdd_<variable frame>, a0_*, w0_*, wd0_* or load_kg";
        match col {
            Some(c) if columns.contains(&c) => {
                return Err(err(format!(
                    "column {} `{}` appears twice",
                    pos + 1,
                    excerpt(name)
                )));
            }
            Some(c) => columns.push(c),
            None => {
                return Err(err(format!(
                    "column {} `{}` is not {known}",
                    pos + 1,
                    excerpt(name)
                )))
            }
        }
    }
    if columns.first() != Some(&Column::Time) {
        return Err(err("the first column must be `time`".into()));
    }
    for (k, &frame) in model.variable_frames.iter().enumerate() {
        for (prefix, c) in [
            ("q_", Column::Q(k)),
            ("qd_", Column::Qd(k)),
            ("qdd_", Column::Qdd(k)),
        ] {
            if !columns.contains(&c) {
                return Err(err(format!("missing column `{prefix}{frame}`")));
            }
        }
    }
    for (prefix, make) in [
        ("a0_", Column::BaseAcc as fn(usize) -> Column),
        ("w0_", Column::BaseVel),
        ("wd0_", Column::BaseAngAcc),
    ] {
        let present = (0..3).filter(|&a| columns.contains(&make(a))).count();
        if present != 0 && present != 3 {
            return Err(err(format!(
                "give all of {prefix}x, {prefix}y, {prefix}z or none"
            )));
        }
    }
    Ok(columns)
}

/// Runs inverse dynamics over every row of `input`, writing `output`. Bad rows are
/// skipped and reported; the rows around them are kept. Lines are read by a
/// [`LineReader`]: a line too long ends the reading ([`BatchReport::stopped`]).
pub fn run(
    model: &Model,
    input: impl Read,
    output: impl Write,
    default_load_kg: f64,
    file: &str,
) -> Result<BatchReport, BatchError> {
    check_default_load(default_load_kg)?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(LineReader::new(input, file));
    let header = reader
        .headers()
        .map_err(|e| match ReadError::from_csv(e, file) {
            Ok(read) => BatchError::Input(read),
            Err(source) => BatchError::Csv {
                file: file.to_string(),
                source,
            },
        })?
        .clone();
    let columns = parse_header(model, &header, file)?;
    let mut writer = TableWriter::new(output, b',');
    let mut out_header = vec!["time".to_string()];
    for &f in &model.variable_frames {
        for c in ["f", "n"] {
            for a in ["x", "y", "z"] {
                out_header.push(format!("{c}{f}_{a}"));
            }
        }
    }
    out_header.extend(model.outputs.iter().map(|o| o.name.clone()));
    writer.line(&out_header.join(","))?;

    let mut report = BatchReport::default();
    let mut state = State::new(model);
    let mut data = Data::new(model);
    let mut record = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                let e = match ReadError::from_csv(e, file) {
                    Ok(long @ ReadError::LineTooLong { .. }) => {
                        report.stopped = Some(long);
                        break;
                    }
                    Ok(read) => return Err(read.into()),
                    Err(e) => e,
                };
                let line = e.position().map_or(0, |p| p.line());
                report.skipped.push(RowError {
                    line,
                    column: String::new(),
                    problem: RowProblem::Csv(e.to_string()),
                });
                continue;
            }
        }
        let line = record.position().map_or(0, |p| p.line());
        let mut time = 0.0;
        let mut base = BaseMotion::standing();
        state.hand_load_kg = default_load_kg;
        let mut bad = None;
        for (value, (&col, name)) in record.iter().zip(columns.iter().zip(header.iter())) {
            let text = || excerpt(value).into_owned();
            let v = match value.parse::<f64>() {
                Ok(v) if !v.is_finite() => Err(RowProblem::NotFinite { text: text() }),
                Ok(v) => match col.bound() {
                    Some(bound) if !bound.contains(v) => Err(RowProblem::OutOfRange {
                        text: text(),
                        bound: *bound,
                    }),
                    _ => Ok(v),
                },
                Err(_) => Err(RowProblem::NotANumber { text: text() }),
            };
            let v = match v {
                Ok(v) => v,
                Err(problem) => {
                    bad = Some((name, problem));
                    break;
                }
            };
            match col {
                Column::Time => time = v,
                Column::Q(k) => state.q[k] = v,
                Column::Qd(k) => state.qd[k] = v,
                Column::Qdd(k) => state.qdd[k] = v,
                Column::BaseAcc(a) => base.linear_acc_in_base[a] = v,
                Column::BaseVel(a) => base.angular_vel_in_base[a] = v,
                Column::BaseAngAcc(a) => base.angular_acc_in_base[a] = v,
                Column::Load => state.hand_load_kg = v,
            }
        }
        if bad.is_none() && record.len() != columns.len() {
            bad = Some((
                "",
                RowProblem::FieldCount {
                    got: record.len(),
                    expected: columns.len(),
                },
            ));
        }
        if let Some((column, problem)) = bad {
            report.skipped.push(RowError {
                line,
                column: column.to_string(),
                problem,
            });
            continue;
        }
        state.base = base;
        rnea(model, &mut data, &state).expect("state sized from the model");
        writer.exact(time);
        for &f in &model.variable_frames {
            data.force[f]
                .iter()
                .chain(data.moment[f].iter())
                .for_each(|&v| _ = writer.exact(v));
        }
        data.named.iter().for_each(|&v| _ = writer.exact(v));
        writer.end_row()?;
        match writer.take_refused().first() {
            None => report.rows_written += 1,
            Some(r) => report.skipped.push(RowError {
                line,
                column: r.name.clone(),
                problem: RowProblem::NonFiniteResult { value: r.value },
            }),
        }
    }
    writer.finish()?;
    Ok(report)
}

/// Writes states in the input format `run` reads (time, q/qd/qdd per variable frame,
/// a0_*, w0_*, wd0_*, load_kg); a state with a non-finite value is refused and fails
/// [`Self::finish`].
pub struct StateWriter<W: Write> {
    writer: TableWriter<W>,
}

impl<W: Write> StateWriter<W> {
    pub fn new(model: &Model, output: W) -> Result<Self, BatchError> {
        let mut writer = TableWriter::new(output, b',');
        let mut header = vec!["time".to_string()];
        for prefix in ["q_", "qd_", "qdd_"] {
            header.extend(model.variable_frames.iter().map(|f| format!("{prefix}{f}")));
        }
        for prefix in ["a0_", "w0_", "wd0_"] {
            header.extend(["x", "y", "z"].iter().map(|a| format!("{prefix}{a}")));
        }
        header.push("load_kg".into());
        writer.line(&header.join(","))?;
        Ok(StateWriter { writer })
    }

    pub fn write(&mut self, time_s: f64, state: &State) -> Result<(), BatchError> {
        let t = &mut self.writer;
        t.exact(time_s);
        for v in [&state.q, &state.qd, &state.qdd] {
            v.iter().for_each(|&x| _ = t.exact(x));
        }
        let b = &state.base;
        for v in [
            &b.linear_acc_in_base,
            &b.angular_vel_in_base,
            &b.angular_acc_in_base,
        ] {
            v.iter().for_each(|&x| _ = t.exact(x));
        }
        t.exact(state.hand_load_kg);
        Ok(t.end_row()?)
    }

    /// Flushes the rows and returns the output.
    pub fn finish(self) -> Result<W, BatchError> {
        Ok(self.writer.finish()?)
    }
}
