//! An analysis written into a folder as it runs: `angles.csv` (the model's named joint
//! angles, degrees), `joints.csv` (its joint variables `q_<frame>`, rad), `loads.csv`,
//! `alerts.csv`, `lifts.csv` (per lift: peaks, and the NIOSH equation where the lift
//! has a hand load), `scores.csv` (RULA and REBA), `action_levels.csv` (time at each
//! action level), the OpenSim files `joints.mot` (the named angles, degrees) and
//! `loads.sto` ([`crate::interchange::formats::opensim`]), the plots `l5s1.png` and `scores.png`
//! ([`super::plot`]), the HTML report `report.html` ([`super::report`]) and `facts.csv`
//! (what the analysis used: calibration, filtering, frames). Times count
//! from the session's first frame, as `inspect`'s do.
//!
//! [`Writer`] is the analysis' [`Sink`]: rows and alerts go in batches to a thread
//! that writes each table row as it comes, so nothing grows with the session. The
//! OpenSim files state their row count in their header: their rows go to an unnamed
//! scratch file in the folder, copied behind the header at the end. The plot keeps a
//! bounded series ([`Decimator`], [`AlertSpans`]); `lifts.csv` is written at the end.
//!
//! The folder is the analysis': files of an earlier analysis there are replaced, but
//! none of them may be an input ([`check`]). Each file is written to a temporary file
//! beside it ([`crate::support::files::Output`]) and all are renamed into place once every one
//! is complete: an analysis that fails leaves the folder as it was.

use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::Instant;

use super::analyze::{Lift, Row, Sink};
use super::cells::{action_level_rows, niosh_flags};
use super::plot::{l5s1_png, quantities_png, AlertSpans, Decimator, PlotError};
use super::report::report_html;
pub use super::report::ReportSpec;
use crate::interchange::formats::opensim;
use crate::model::{Model, NamedAngle};
use crate::pipeline::ergonomics::{ScoreSample, TimeAtLevel};
use crate::pipeline::loads::{L5S1Outputs, MissingOutput};
use crate::pipeline::monitor::{Alert, Limits, Phase, Quantity};
use crate::scores::niosh::{End, EndResult};
use crate::support::files::{check_outputs, Output, WriteError};
use crate::support::table::TableWriter;

/// The files an analysis writes into its folder (the plots and the report last).
pub const FILES: [&str; 13] = [
    "angles.csv",
    "joints.csv",
    "loads.csv",
    "alerts.csv",
    "joints.mot",
    "loads.sto",
    "lifts.csv",
    "scores.csv",
    "action_levels.csv",
    "facts.csv",
    "l5s1.png",
    "scores.png",
    "report.html",
];

/// The plots among [`FILES`].
const PLOTS: [&str; 2] = ["l5s1.png", "scores.png"];

/// Refuses an analysis into `dir` where one of its [`FILES`] is one of `inputs` (the
/// session, the configuration, the model file; through any name). Call it before
/// [`Writer::create`].
pub fn check(dir: &Path, inputs: &[&Path]) -> Result<(), OutputError> {
    let files: Vec<PathBuf> = FILES.iter().map(|f| dir.join(f)).collect();
    let files: Vec<&Path> = files.iter().map(PathBuf::as_path).collect();
    Ok(check_outputs(inputs, &files, true)?)
}

/// The plot to draw beside the tables, as a PNG, an HTML report, or both.
#[derive(Debug, Clone)]
pub struct Plot {
    pub title: String,
    /// The alert levels drawn.
    pub limits: Limits,
    /// Whether to draw `l5s1.png`.
    pub png: bool,
    /// Whether to write `report.html`, and what it says besides the plot and tables.
    pub report: Option<ReportSpec>,
}

/// Why the outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// An output is an input, or could not be created or written.
    #[error(transparent)]
    File(#[from] WriteError),
    #[error(transparent)]
    Model(#[from] MissingOutput),
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Buffer of each scratch file, bytes.
const BUFFER: usize = 1 << 16;

/// Rows handed to the writing thread at a time.
const BATCH: usize = 512;

/// Batches on their way to the writing thread at most: more than a zero-phase window's
/// rows (14 240 at 100 Hz), so the pipeline hands over a window and goes on (about
/// 11 MB).
const IN_FLIGHT: usize = 32;

/// Creates the output file `path` (its temporary file): the one place outputs are
/// opened.
fn create(path: &Path) -> Result<Output, OutputError> {
    Ok(Output::create(path)?)
}

/// Flushes the output file `path`; it is renamed into place with the others.
fn close(mut out: Output, path: &Path) -> Result<Output, OutputError> {
    out.flush().map_err(|source| write_error(path, source))?;
    Ok(out)
}

fn write_error(path: &Path, source: std::io::Error) -> OutputError {
    OutputError::File(WriteError::Write {
        file: path.display().to_string(),
        source,
    })
}

/// A table being written to the output file `path`.
struct Table {
    path: PathBuf,
    t: TableWriter<Output>,
}

impl Table {
    fn create(path: PathBuf, sep: u8, header: &str) -> Result<Self, OutputError> {
        let mut t = Table {
            t: TableWriter::new(create(&path)?, sep),
            path,
        };
        t.io(|t| t.line(header))?;
        Ok(t)
    }

    /// Runs `write` on the table, naming the file in its error.
    fn io<T>(
        &mut self,
        write: impl FnOnce(&mut TableWriter<Output>) -> std::io::Result<T>,
    ) -> Result<T, OutputError> {
        write(&mut self.t).map_err(|source| write_error(&self.path, source))
    }

    fn close(self) -> Result<Output, OutputError> {
        let out = self
            .t
            .finish()
            .map_err(|source| write_error(&self.path, source))?;
        close(out, &self.path)
    }
}

/// An OpenSim storage file: its rows into a scratch file, the header (with the row
/// count) and then the rows into the output at the end.
struct Storage {
    path: PathBuf,
    out: Output,
    rows: TableWriter<BufWriter<File>>,
    count: usize,
}

impl Storage {
    /// `header` is the file's header for any row count: the refused rows are reported
    /// by their line in the whole file.
    fn create(path: PathBuf, header: &str) -> Result<Self, OutputError> {
        let out = create(&path)?;
        let scratch = scratch(&path)?;
        Ok(Storage {
            path,
            out,
            rows: TableWriter::behind(BufWriter::with_capacity(BUFFER, scratch), b'\t', header),
            count: 0,
        })
    }

    fn row(
        &mut self,
        write: impl FnOnce(&mut TableWriter<BufWriter<File>>) -> std::io::Result<()>,
    ) -> Result<(), OutputError> {
        self.count += 1;
        write(&mut self.rows).map_err(|source| write_error(&self.path, source))
    }

    /// Writes the header `header(rows)` and the rows.
    fn close(self, header: impl FnOnce(usize) -> String) -> Result<Output, OutputError> {
        let Storage {
            path,
            mut out,
            rows,
            count,
        } = self;
        let write = |source| write_error(&path, source);
        let mut scratch = rows
            .finish()
            .and_then(|b| b.into_inner().map_err(|e| e.into_error()))
            .map_err(write)?;
        scratch.rewind().map_err(write)?;
        out.write_all(header(count).as_bytes()).map_err(write)?;
        out.write_all(b"\n").map_err(write)?;
        std::io::copy(&mut scratch, &mut out).map_err(write)?;
        close(out, &path)
    }
}

/// An unnamed scratch file in `path`'s folder (it goes when closed).
fn scratch(path: &Path) -> Result<File, OutputError> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    tempfile::tempfile_in(dir).map_err(|source| {
        OutputError::File(WriteError::Create {
            file: dir.display().to_string(),
            source,
        })
    })
}

/// What the analysis hands the writing thread.
enum Message {
    Rows(Vec<Row>),
    Alerts(Vec<Alert>),
    Scores(Vec<ScoreSample>),
    /// The end, with the lifts, the time at each action level and the report's facts
    /// known only then.
    Finish(Vec<Lift>, TimeAtLevel, Vec<(String, String)>),
}

/// Everything the writing thread writes.
struct Files {
    dir: PathBuf,
    t0_ns: u64,
    l5s1: L5S1Outputs,
    angles: Vec<NamedAngle>,
    out_names: Vec<String>,
    /// One row's named angles, rad.
    angle_row: Vec<f64>,
    angles_csv: Table,
    joints: Table,
    loads: Table,
    alerts: Table,
    scores: Table,
    mot: Storage,
    sto: Storage,
    /// The plots: the L5/S1 series, the alerts, and the RULA and REBA series.
    plot: Option<(Plot, Decimator, AlertSpans, Decimator)>,
}

impl Files {
    fn secs(&self, t_ns: u64) -> f64 {
        t_ns.saturating_sub(self.t0_ns) as f64 * 1e-9
    }

    fn rows(&mut self, rows: &[Row]) -> Result<(), OutputError> {
        let t0 = self.t0_ns;
        let m = self.l5s1.moments;
        for r in rows {
            let t = self.secs(r.time_ns);
            for (v, a) in self.angle_row.iter_mut().zip(&self.angles) {
                *v = a.of(&r.q);
            }
            let angles = &self.angle_row;
            self.angles_csv.io(|a| {
                a.num(t, 3).int(r.sequence);
                angles.iter().for_each(|v| _ = a.num(v.to_degrees(), 3));
                a.end_row()
            })?;
            self.joints.io(|j| {
                j.num(t, 3).int(r.sequence);
                r.q.iter().for_each(|v| _ = j.num(*v, 6));
                j.end_row()
            })?;
            self.loads.io(|l| {
                l.num(t, 3).int(r.sequence).num(r.hand_load_kg, 2);
                r.named.iter().for_each(|v| _ = l.num(*v, 3));
                l.num(r.compression_n, 1);
                l.end_row()
            })?;
            self.mot.row(|w| opensim::joint_angles_row(w, t, angles))?;
            self.sto.row(|w| opensim::joint_loads_row(w, r, t0))?;
            if let Some((_, series, _, _)) = &mut self.plot {
                series.push(t, [r.named[m[0]], r.named[m[1]], r.named[m[2]], r.compression_n]);
            }
        }
        Ok(())
    }

    fn alerts(&mut self, alerts: &[Alert]) -> Result<(), OutputError> {
        for e in alerts {
            let (start, end) = (self.secs(e.start_ns), self.secs(e.end_ns));
            self.alerts.io(|t| {
                t.text(if e.phase == Phase::Start { "start" } else { "end" })
                    .text(e.quantity.name())
                    .text(e.severity.name())
                    .num(e.level, 3)
                    .num(start, 3);
                if e.phase == Phase::End {
                    t.num(end, 3);
                } else {
                    t.text("");
                }
                // A lift beyond the NIOSH equation's range has an infinite index.
                if e.peak.is_finite() {
                    t.num(e.peak, 2);
                } else {
                    t.text("inf");
                }
                t.num(e.impulse, 1);
                t.end_row()
            })?;
            if let Some((_, _, spans, _)) = &mut self.plot {
                spans.push(e);
            }
        }
        Ok(())
    }

    fn scores(&mut self, samples: &[ScoreSample]) -> Result<(), OutputError> {
        let score = |v: Option<u8>| v.map_or(String::new(), |v| v.to_string());
        for s in samples {
            let t = self.secs(s.time_ns);
            let (r, b) = (&s.rula, &s.reba);
            self.scores.io(|w| {
                w.num(t, 3).int(s.sequence);
                for v in [r.grand, r.action_level, b.reba, b.risk.map(|x| x.action_level())] {
                    w.text(&score(v));
                }
                w.num(s.trunk_flexion_deg, 1);
                for v in [
                    r.arms[0].upper_arm,
                    r.arms[1].upper_arm,
                    r.arms[0].lower_arm,
                    r.arms[1].lower_arm,
                ]
                .into_iter()
                .chain([r.arms[0].wrist, r.arms[1].wrist, r.neck, r.trunk, r.legs])
                .chain([b.trunk, b.neck, b.legs, b.arms[0].upper_arm, b.arms[1].upper_arm])
                {
                    w.text(&score(v));
                }
                w.int(u64::from(r.muscle_use))
                    .int(u64::from(r.force_load))
                    .int(u64::from(b.load_force))
                    .int(u64::from(b.activity));
                w.end_row()
            })?;
            if let Some((_, _, _, series)) = &mut self.plot {
                let v = |x: Option<u8>| x.map_or(f64::NAN, f64::from);
                series.push(t, [v(r.grand), v(b.reba), f64::NAN, f64::NAN]);
            }
        }
        Ok(())
    }

    /// Completes every file, draws the plot and renames them all into place.
    fn close(
        self,
        lifts: &[Lift],
        time_at_level: &TimeAtLevel,
        late_facts: Vec<(String, String)>,
    ) -> Result<(), OutputError> {
        let secs = |t| self.secs(t);
        let mut table = Table::create(self.dir.join("lifts.csv"), b',', LIFTS_HEADER)?;
        for (i, l) in lifts.iter().enumerate() {
            table.io(|t| {
                t.int(i as u64 + 1)
                    .num(secs(l.start_ns), 3)
                    .num(secs(l.end_ns), 3)
                    .num(l.peaks[0], 1)
                    .num(l.peaks[1], 1)
                    .num(l.peaks[2], 1)
                    .num(l.peaks[3], 0);
                match &l.niosh {
                    None => (0..LIFTS_NIOSH_COLUMNS).for_each(|_| _ = t.text("")),
                    Some(n) => {
                        t.num(n.load_kg, 2).num(n.frequency_per_min, 2).num(n.result.d, 1);
                        for (g, e) in [
                            (&n.origin, &n.result.origin),
                            (&n.destination, &n.result.destination),
                        ] {
                            t.num(g.h_m * 100.0, 1).num(g.v_m * 100.0, 1).num(g.a_deg, 1);
                            niosh_end(t, e);
                        }
                        match n.lifting_index() {
                            Some(li) => t.num(li, 3),
                            None => t.text(""),
                        };
                        t.text(match n.result.governing {
                            End::Origin => "origin",
                            End::Destination => "destination",
                        });
                        t.text(&niosh_flags(
                            n.result.origin.flags.0,
                            n.result.destination.flags.0,
                        ));
                    }
                }
                t.end_row()
            })?;
        }
        let mut levels = Table::create(
            self.dir.join("action_levels.csv"),
            b',',
            "method,action_level,seconds,share",
        )?;
        for (method, level, seconds, share) in action_level_rows(time_at_level) {
            levels.io(|w| {
                w.text(method).text(&level).num(seconds, 2).num(share, 4);
                w.end_row()
            })?;
        }
        let mut facts = Table::create(self.dir.join("facts.csv"), b',', "fact,value")?;
        for (fact, value) in &late_facts {
            facts.io(|w| {
                w.quoted(fact).quoted(value);
                w.end_row()
            })?;
        }
        let mut done = vec![
            facts.close()?,
            self.angles_csv.close()?,
            self.joints.close()?,
            self.loads.close()?,
            self.alerts.close()?,
            self.scores.close()?,
            levels.close()?,
        ];
        let angle_names: Vec<&str> = self.angles.iter().map(|a| a.name.as_str()).collect();
        done.push(
            self.mot
                .close(|n| opensim::joint_angles_header(n, &angle_names))?,
        );
        let out_names: Vec<&str> = self.out_names.iter().map(String::as_str).collect();
        done.push(self.sto.close(|n| opensim::joint_loads_header(n, &out_names))?);
        done.push(table.close()?);
        let (mut png_done, mut report_done) = (false, false);
        if let Some((plot, series, spans, scores)) = &self.plot {
            let series = series.series();
            let named = |png: &Output, e: PlotError| PlotError {
                path: png.target().display().to_string(),
                ..e
            };
            if plot.png {
                let png = create(&self.dir.join("l5s1.png"))?;
                l5s1_png(
                    png.temp_path(),
                    &plot.title,
                    &series,
                    spans.spans(),
                    self.t0_ns,
                    &plot.limits,
                )
                .map_err(|e| named(&png, e))?;
                done.push(png);
                let png = create(&self.dir.join("scores.png"))?;
                quantities_png(
                    png.temp_path(),
                    &format!("{}: RULA and REBA", plot.title),
                    &[Quantity::Rula, Quantity::Reba],
                    &scores.series(),
                    spans.spans(),
                    self.t0_ns,
                    &plot.limits,
                )
                .map_err(|e| named(&png, e))?;
                done.push(png);
                png_done = true;
            }
            if let Some(spec) = &plot.report {
                let path = self.dir.join("report.html");
                let mut spec = spec.clone();
                spec.facts.extend(late_facts);
                let html = report_html(
                    &spec,
                    &series,
                    spans.spans(),
                    self.t0_ns,
                    &plot.limits,
                    lifts,
                    &scores.series(),
                    time_at_level,
                );
                let mut out = create(&path)?;
                out.write_all(html.as_bytes())
                    .map_err(|source| write_error(&path, source))?;
                done.push(close(out, &path)?);
                report_done = true;
            }
        }
        for out in done {
            out.commit()?;
        }
        // No stale plot or report of an earlier analysis beside these tables.
        if !png_done {
            for png in PLOTS {
                let _ = std::fs::remove_file(self.dir.join(png));
            }
        }
        if !report_done {
            let _ = std::fs::remove_file(self.dir.join("report.html"));
        }
        Ok(())
    }
}

/// Writes the tables of an analysis of `model` and, with a plot, its plot into a
/// folder as rows and alerts come ([`Sink`]); [`Writer::finish`] completes them.
pub struct Writer {
    rows: Vec<Row>,
    tx: Option<SyncSender<Message>>,
    thread: Option<JoinHandle<Result<f64, OutputError>>>,
}

impl Writer {
    /// Creates the folder `dir` (if missing) and the output files' temporary files;
    /// `t0_ns` is the sensor time of the session's first frame. Without `plot`, a plot
    /// of an earlier analysis there is removed once the tables are in place.
    pub fn create(dir: &Path, model: &Model, t0_ns: u64, plot: Option<Plot>) -> Result<Self, OutputError> {
        std::fs::create_dir_all(dir).map_err(|source| WriteError::Create {
            file: dir.display().to_string(),
            source,
        })?;
        let q_names: Vec<String> = model.variable_frames.iter().map(|f| format!("q_{f}")).collect();
        let out_names: Vec<String> = model.outputs.iter().map(|o| o.name.clone()).collect();
        let angle_names: Vec<&str> = model.angles.iter().map(|a| a.name.as_str()).collect();
        let files = Files {
            dir: dir.to_path_buf(),
            t0_ns,
            l5s1: L5S1Outputs::find(model)?,
            angles: model.angles.clone(),
            angle_row: vec![0.0; model.angles.len()],
            angles_csv: Table::create(
                dir.join("angles.csv"),
                b',',
                &["time_s", "sequence"]
                    .iter()
                    .chain(&angle_names)
                    .copied()
                    .collect::<Vec<_>>()
                    .join(","),
            )?,
            joints: Table::create(
                dir.join("joints.csv"),
                b',',
                &format!("time_s,sequence,{}", q_names.join(",")),
            )?,
            loads: Table::create(
                dir.join("loads.csv"),
                b',',
                &format!(
                    "time_s,sequence,hand_load_kg,{},l5s1_compression_n",
                    out_names.join(",")
                ),
            )?,
            alerts: Table::create(
                dir.join("alerts.csv"),
                b',',
                "phase,quantity,severity,level,start_s,end_s,peak,impulse",
            )?,
            scores: Table::create(dir.join("scores.csv"), b',', SCORES_HEADER)?,
            mot: Storage::create(
                dir.join("joints.mot"),
                &opensim::joint_angles_header(0, &angle_names),
            )?,
            sto: Storage::create(
                dir.join("loads.sto"),
                &opensim::joint_loads_header(0, &out_names.iter().map(String::as_str).collect::<Vec<_>>()),
            )?,
            plot: plot.map(|p| {
                (
                    p,
                    Decimator::default(),
                    AlertSpans::default(),
                    Decimator::default(),
                )
            }),
            out_names,
        };
        let (tx, rx) = sync_channel(IN_FLIGHT);
        let thread = std::thread::Builder::new()
            .name("analysis outputs".into())
            .spawn(move || write_all(files, rx))
            .map_err(|source| WriteError::Create {
                file: dir.display().to_string(),
                source,
            })?;
        Ok(Writer {
            rows: Vec::with_capacity(BATCH),
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    fn send(&mut self, message: Message) -> Result<(), OutputError> {
        let sent = self.tx.as_ref().is_some_and(|tx| tx.send(message).is_ok());
        if sent {
            return Ok(());
        }
        // The writing thread stopped at an error.
        self.tx = None;
        self.join().map(drop)
    }

    fn join(&mut self) -> Result<f64, OutputError> {
        match self.thread.take() {
            Some(t) => t.join().expect("the output thread panicked"),
            None => Ok(0.0),
        }
    }

    /// Writes the rows still held, `lifts.csv` of `lifts`, `action_levels.csv` of
    /// `time_at_level`, completes the OpenSim files and draws the plots and the report
    /// (with `late_facts` after the plot's own). Returns the time the writing thread was
    /// busy, s.
    pub fn finish(
        mut self,
        lifts: &[Lift],
        time_at_level: &TimeAtLevel,
        late_facts: Vec<(String, String)>,
    ) -> Result<f64, OutputError> {
        if !self.rows.is_empty() {
            let rows = std::mem::take(&mut self.rows);
            self.send(Message::Rows(rows))?;
        }
        self.send(Message::Finish(lifts.to_vec(), *time_at_level, late_facts))?;
        self.tx = None;
        self.join()
    }
}

/// The writing thread: every message until [`Message::Finish`]; the time it was busy,
/// s. Without it (the analysis failed) the files stay incomplete.
fn write_all(mut files: Files, rx: Receiver<Message>) -> Result<f64, OutputError> {
    let mut busy = 0.0;
    for message in rx {
        let started = Instant::now();
        match message {
            Message::Rows(rows) => files.rows(&rows)?,
            Message::Alerts(alerts) => files.alerts(&alerts)?,
            Message::Scores(scores) => files.scores(&scores)?,
            Message::Finish(lifts, levels, facts) => {
                files.close(&lifts, &levels, facts)?;
                return Ok(busy + started.elapsed().as_secs_f64());
            }
        }
        busy += started.elapsed().as_secs_f64();
    }
    Ok(busy)
}

impl Sink for Writer {
    type Error = OutputError;

    fn rows(&mut self, rows: &[Row]) -> Result<(), OutputError> {
        for chunk in rows.chunks(BATCH) {
            self.rows.extend_from_slice(chunk);
            if self.rows.len() >= BATCH {
                let full = std::mem::replace(&mut self.rows, Vec::with_capacity(BATCH));
                self.send(Message::Rows(full))?;
            }
        }
        Ok(())
    }

    fn alerts(&mut self, alerts: &[Alert]) -> Result<(), OutputError> {
        if alerts.is_empty() {
            return Ok(());
        }
        self.send(Message::Alerts(alerts.to_vec()))
    }

    fn scores(&mut self, scores: &[ScoreSample]) -> Result<(), OutputError> {
        if scores.is_empty() {
            return Ok(());
        }
        self.send(Message::Scores(scores.to_vec()))
    }
}

/// `lifts.csv`: the peaks of every lift, then the NIOSH equation of a lift with a hand
/// load (empty without one): load, F, D, each end's H, V, A (cm, degrees), multipliers,
/// RWL (kg) and LI, the governing LI (empty beyond the equation's range), the governing
/// end and the flags (`origin:H>63` ...).
const LIFTS_HEADER: &str = "lift,start_s,end_s,peak_extension_nm,peak_lateral_flexion_nm,peak_twist_nm,peak_compression_n,\
load_kg,frequency_per_min,travel_cm,\
origin_h_cm,origin_v_cm,origin_a_deg,origin_hm,origin_vm,origin_dm,origin_am,origin_fm,origin_cm,origin_rwl_kg,origin_li,\
destination_h_cm,destination_v_cm,destination_a_deg,destination_hm,destination_vm,destination_dm,destination_am,destination_fm,destination_cm,destination_rwl_kg,destination_li,\
lifting_index,governing,niosh_flags";

/// Columns of [`LIFTS_HEADER`] after the peaks.
const LIFTS_NIOSH_COLUMNS: usize = 3 + 2 * 11 + 3;

/// `scores.csv`: RULA and REBA with their action levels, the trunk's flexion against
/// the upright, the part scores and the adjustments (empty: not measured).
const SCORES_HEADER: &str = "time_s,sequence,rula,rula_action_level,reba,reba_action_level,trunk_flexion_deg,\
rula_upper_arm_right,rula_upper_arm_left,rula_lower_arm_right,rula_lower_arm_left,rula_wrist_right,rula_wrist_left,\
rula_neck,rula_trunk,rula_legs,reba_trunk,reba_neck,reba_legs,reba_upper_arm_right,reba_upper_arm_left,\
rula_muscle_use,rula_force_load,reba_load_force,reba_activity";

/// One end's multipliers, RWL and LI (empty beyond the range).
fn niosh_end(t: &mut TableWriter<Output>, e: &EndResult) {
    let m = &e.multipliers;
    for v in [m.hm, m.vm, m.dm, m.am, m.fm, m.cm] {
        t.num(v, 3);
    }
    t.num(e.rwl, 2);
    match e.li {
        Some(li) => t.num(li, 3),
        None => t.text(""),
    };
}
