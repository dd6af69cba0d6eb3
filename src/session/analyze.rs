//! `ergostream analyze`: the whole pipeline over a session file, in-process, as fast
//! as the machine goes.
//!
//! - `--live`: the live pipeline, frame by frame, as `run` would.
//! - `--offline` (default): the whole recording is known, so the paper's filter runs
//!   zero-phase (6th-order Butterworth at 2.5 Hz, forward and backward) on the raw
//!   joint angles and the raw base signals; rates and accelerations are central
//!   differences; nothing is delayed.
//!
//! Writes `joints.csv`, `loads.csv`, `alerts.csv`, `lifts.csv`, the OpenSim files
//! `joints.mot` (angles in degrees) and `loads.sto`, and the plot `l5s1.png` into
//! `--out` and
//! prints the per-lift peaks (the paper's table 7 quantities). A lift is an episode
//! with a hand load above zero (from the session's hand-load records), or without
//! them, an episode of L5/S1 extension above the lift level.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use ergostream_proto::{ImuFrame, TruthFrame};

use super::format::{open, Record};
use super::table::TableWriter;
use crate::cli::BodyArgs;
use crate::dynamics::RneaError;
use crate::model::Model;
use crate::pipeline::loads::{L5S1Outputs, MissingOutput, TruthLoads};
use crate::pipeline::monitor::{Alert, Phase};
use crate::pipeline::recording::{Filtering, RecordingError};
use crate::pipeline::{PipelineConfig, PipelineError};

pub use crate::pipeline::recording::Row;

#[derive(Debug, Clone, Args)]
pub struct AnalyzeArgs {
    /// Session file (`.ergo`).
    pub file: PathBuf,
    /// The live (causal) filter instead of the zero-phase one.
    #[arg(long, conflicts_with = "offline")]
    pub live: bool,
    /// Zero-phase filtering of the paper's Butterworth (the default).
    #[arg(long)]
    pub offline: bool,
    /// Output folder (default: next to the file, `<name>_analysis`).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Service configuration (TOML): its limits for the session's subject apply, and
    /// with `--live` its filter.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// No PNG plot.
    #[arg(long)]
    pub no_plot: bool,
    #[command(flatten)]
    pub body: BodyArgs,
}

/// Peaks of one lift.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lift {
    pub start_ns: u64,
    pub end_ns: u64,
    /// Largest |value| over the lift: extension, lateral flexion, twist (N m),
    /// compression (N).
    pub peaks: [f64; 4],
}

/// What an analysis found.
pub struct Analysis {
    pub rows: Vec<Row>,
    pub alerts: Vec<Alert>,
    pub lifts: Vec<Lift>,
    /// Frames through the pipeline per second of wall-clock time (excluding file
    /// reading and writing).
    pub frames_per_s: f64,
    pub skipped: u64,
    pub damage: Option<String>,
    /// Against the session's truth records, where it has them: RMSE of L5/S1
    /// extension, lateral flexion, twist (N m) and compression (N), the true peak
    /// extension, and the frames compared.
    pub truth_rmse: Option<([f64; 4], f64, usize)>,
}

/// What `analyze` reads from a session.
pub struct Input {
    pub frames: Vec<ImuFrame>,
    /// The session's nominal frame rate, Hz.
    pub rate_hz: f64,
    /// Hand-load changes: (sensor time ns, kg).
    pub loads: Vec<(u64, f64)>,
    pub truth: Vec<TruthFrame>,
    pub damage: Option<String>,
    pub subject_id: u32,
}

/// Reads a session's IMU frames, hand-load changes and truth.
pub fn read(path: &Path) -> Result<Input> {
    let mut reader = open(path)?;
    let (mut frames, mut loads, mut truth, mut damage) = (Vec::new(), Vec::new(), Vec::new(), None);
    while let Some(r) = reader.next_record() {
        match r {
            Ok(Record::Imu(f)) => frames.push(*f),
            Ok(Record::HandLoad(h)) if h.kg.is_finite() && h.kg >= 0.0 => loads.push((h.timestamp_ns, h.kg)),
            Ok(Record::HandLoad(h)) => {
                tracing::warn!(kg = h.kg, "hand load ignored: not a non-negative mass")
            }
            Ok(Record::Truth(t)) => truth.push(*t),
            Ok(_) => {}
            Err(e) => {
                damage = Some(e.to_string());
                break;
            }
        }
    }
    Ok(Input {
        rate_hz: reader.header.rate_hz,
        subject_id: reader.header.subject_id,
        frames,
        loads,
        truth,
        damage,
    })
}

/// Why rows cannot be compared with truth.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error("the model")]
    Model(#[from] MissingOutput),
    #[error("inverse dynamics of the truth")]
    Dynamics(#[from] RneaError),
}

/// RMSE of the rows against the truth of the instant they describe.
fn compare(
    model: &Model,
    rows: &[Row],
    truth: &[TruthFrame],
) -> Result<Option<([f64; 4], f64, usize)>, CompareError> {
    let l5s1 = L5S1Outputs::find(model)?;
    let mut truth_loads = TruthLoads::new(model)?;
    let by_sequence: ahash::AHashMap<u64, &TruthFrame> = truth.iter().map(|t| (t.sequence, t)).collect();
    let (mut sq, mut n, mut peak) = ([0.0; 4], 0usize, 0.0f64);
    for r in rows {
        let Some(t) = by_sequence.get(&r.described) else {
            continue;
        };
        let want = truth_loads.process(model, t)?.values();
        let got = [
            r.named[l5s1.moments[0]],
            r.named[l5s1.moments[1]],
            r.named[l5s1.moments[2]],
            r.compression_n,
        ];
        for i in 0..4 {
            sq[i] += (got[i] - want[i]).powi(2);
        }
        peak = peak.max(want[0]);
        n += 1;
    }
    Ok((n > 0).then(|| (sq.map(|s| (s / n as f64).sqrt()), peak, n)))
}

/// Runs the analysis of the frames of a session recorded at `config.rate_hz`: the live
/// assembly, or with `offline` the zero-phase one (`config.filter` is then not used).
pub fn analyze(
    model: &Model,
    frames: &[ImuFrame],
    loads: &[(u64, f64)],
    config: PipelineConfig,
    offline: bool,
) -> Result<Analysis, RecordingError> {
    let l5s1 = L5S1Outputs::find(model).map_err(PipelineError::from)?;
    let filtering = if offline {
        Filtering::ZeroPhase
    } else {
        Filtering::Live
    };
    let started = Instant::now();
    let recording = crate::pipeline::recording::run(model, frames, loads, config, filtering)?;
    let elapsed = started.elapsed().as_secs_f64();
    let lifts = lifts(&recording.rows, loads, &l5s1, config.limits.lift_extension_nm);
    Ok(Analysis {
        frames_per_s: frames.len() as f64 / elapsed.max(1e-9),
        rows: recording.rows,
        alerts: recording.alerts,
        lifts,
        skipped: recording.skipped,
        damage: None,
        truth_rmse: None,
    })
}

/// Longest break in the data a lift spans, ns.
const LIFT_BREAK_NS: u64 = 1_000_000_000;

/// Lifts: hand-load episodes if the session has them, else extension episodes.
fn lifts(rows: &[Row], loads: &[(u64, f64)], l5s1: &L5S1Outputs, lift_nm: f64) -> Vec<Lift> {
    let has_loads = loads.iter().any(|l| l.1 > 0.0);
    let mut out = Vec::new();
    let mut current: Option<Lift> = None;
    for r in rows
        .iter()
        .filter(|r| r.flags & ergostream_proto::flags::WARMING_UP == 0)
    {
        // A lift does not span a break in the data.
        if let Some(l) = current.filter(|l| r.time_ns > l.end_ns + LIFT_BREAK_NS) {
            out.push(l);
            current = None;
        }
        let ext = r.named[l5s1.moments[0]];
        let on = if has_loads {
            r.hand_load_kg > 0.0
        } else if current.is_some() {
            ext >= 0.5 * lift_nm
        } else {
            ext >= lift_nm
        };
        match (&mut current, on) {
            (None, true) => {
                current = Some(Lift {
                    start_ns: r.time_ns,
                    end_ns: r.time_ns,
                    peaks: [0.0; 4],
                })
            }
            (Some(l), false) => {
                out.push(*l);
                current = None;
            }
            _ => {}
        }
        if let Some(l) = &mut current {
            l.end_ns = r.time_ns;
            let v = [
                r.named[l5s1.moments[0]],
                r.named[l5s1.moments[1]],
                r.named[l5s1.moments[2]],
                r.compression_n,
            ];
            for (p, x) in l.peaks.iter_mut().zip(v) {
                *p = p.max(x.abs());
            }
        }
    }
    out.extend(current);
    out
}

type Table = TableWriter<std::io::BufWriter<std::fs::File>>;

/// Writes `header` and `n` rows, row `i` by `row(table, i)` (CSV, or OpenSim storage
/// with its header).
fn write_table(
    path: &Path,
    sep: u8,
    header: &str,
    n: usize,
    mut row: impl FnMut(&mut Table, usize),
) -> Result<()> {
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut t = TableWriter::new(std::io::BufWriter::with_capacity(1 << 16, file), sep);
    let mut write = || -> std::io::Result<()> {
        t.line(header)?;
        for i in 0..n {
            row(&mut t, i);
            t.end_row()?;
        }
        Ok(())
    };
    write()
        .and_then(|_| t.finish().map(drop))
        .with_context(|| format!("writing {}", path.display()))
}

pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let model = args.body.build()?;
    let started = Instant::now();
    let input = read(&args.file)?;
    let read_s = started.elapsed().as_secs_f64();
    let frames = &input.frames;
    if frames.is_empty() {
        bail!("{}: no IMU frames", args.file.display());
    }
    if let Some(d) = &input.damage {
        eprintln!("warning: {d}; analysing the records before it");
    }
    let offline = !args.live;
    let service = match &args.config {
        Some(p) => crate::service::ServiceConfig::load(p)?,
        None => crate::service::ServiceConfig::default(),
    };
    let config = PipelineConfig {
        rate_hz: input.rate_hz,
        limits: service.limits_for(input.subject_id),
        filter: crate::pipeline::filter_choice(&service.filter).context("filter")?,
        ..PipelineConfig::default()
    };
    let derived = frames.iter().any(|f| {
        let foot = &f.samples[ergostream_proto::SensorSite::RightFoot as usize];
        f.valid_mask != 0 && foot.status & ergostream_proto::status::GYRO_DERIVED != 0
    });
    if derived && !offline {
        eprintln!(
            "warning: {}: angular rates derived from orientations (an imported table): the live \
             filter takes them as measured and their noise reaches the loads; --offline is the \
             analysis for such data",
            args.file.display()
        );
    }
    let mut a = analyze(&model, frames, &input.loads, config, offline)
        .with_context(|| format!("analysing {}", args.file.display()))?;
    if a.rows.is_empty() {
        let absent = super::absent_sensors(frames);
        if !absent.is_empty() {
            bail!(
                "{}: no output: calibration needs all 16 sensors; never present: {}",
                args.file.display(),
                absent.join(", ")
            );
        }
        bail!(
            "{}: no output: no still N-pose of {} s to calibrate from (a session must start with one)",
            args.file.display(),
            config.stillness.hold_s
        );
    }
    a.damage = input.damage.clone();
    a.truth_rmse = compare(&model, &a.rows, &input.truth)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args
            .file
            .file_stem()
            .map_or("session".into(), |s| s.to_string_lossy().into_owned());
        args.file.with_file_name(format!("{stem}_analysis"))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    // Times in the outputs count from the session's first frame, as `inspect`'s do.
    let t0 = frames[0].timestamp_ns;
    let secs = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
    let written = Instant::now();
    let rows = &a.rows;
    let q_names: Vec<String> = model.variable_frames.iter().map(|f| format!("q_{f}")).collect();
    let out_names: Vec<&str> = model.outputs.iter().map(|o| o.name.as_str()).collect();
    // The tables and the plot are independent: written side by side.
    std::thread::scope(|s| -> Result<()> {
        let mut jobs = Vec::new();
        jobs.push(s.spawn(|| {
            write_table(
                &out.join("joints.csv"),
                b',',
                &format!("time_s,sequence,{}", q_names.join(",")),
                rows.len(),
                |t, i| {
                    let r = &rows[i];
                    t.num(secs(r.time_ns), 3).int(r.sequence);
                    r.q.iter().for_each(|v| _ = t.num(*v, 6));
                },
            )
        }));
        jobs.push(s.spawn(|| {
            write_table(
                &out.join("loads.csv"),
                b',',
                &format!(
                    "time_s,sequence,hand_load_kg,{},l5s1_compression_n",
                    out_names.join(",")
                ),
                rows.len(),
                |t, i| {
                    let r = &rows[i];
                    t.num(secs(r.time_ns), 3).int(r.sequence).num(r.hand_load_kg, 2);
                    r.named.iter().for_each(|v| _ = t.num(*v, 3));
                    t.num(r.compression_n, 1);
                },
            )
        }));
        jobs.push(s.spawn(|| {
            write_table(
                &out.join("alerts.csv"),
                b',',
                "phase,quantity,severity,level,start_s,end_s,peak,impulse",
                a.alerts.len(),
                |t, i| {
                    let e = &a.alerts[i];
                    t.text(if e.phase == Phase::Start { "start" } else { "end" })
                        .text(e.quantity.name())
                        .text(e.severity.name())
                        .num(e.level, 3)
                        .num(secs(e.start_ns), 3);
                    if e.phase == Phase::End {
                        t.num(secs(e.end_ns), 3);
                    } else {
                        t.text("");
                    }
                    t.num(e.peak, 1).num(e.impulse, 1);
                },
            )
        }));
        // OpenSim storage files: joint angles (.mot, degrees) and named joint loads (.sto).
        jobs.push(s.spawn(|| {
            write_table(
                &out.join("joints.mot"),
                b'\t',
                &format!(
                    "joints\nversion=1\nnRows={}\nnColumns={}\ninDegrees=yes\nendheader\ntime\t{}",
                    rows.len(),
                    q_names.len() + 1,
                    q_names.join("\t")
                ),
                rows.len(),
                |t, i| {
                    let r = &rows[i];
                    t.num(secs(r.time_ns), 6);
                    r.q.iter().for_each(|v| _ = t.num(v.to_degrees(), 6));
                },
            )
        }));
        jobs.push(s.spawn(|| write_table(
            &out.join("loads.sto"),
            b'\t',
            &format!(
                "loads\nversion=1\nnRows={}\nnColumns={}\ninDegrees=no\nendheader\ntime\t{}\tl5s1_compression_n",
                rows.len(),
                out_names.len() + 2,
                out_names.join("\t")
            ),
            rows.len(),
            |t, i| {
                let r = &rows[i];
                t.num(secs(r.time_ns), 6);
                r.named.iter().for_each(|v| _ = t.num(*v, 6));
                t.num(r.compression_n, 3);
            },
        )));
        jobs.push(s.spawn(|| {
            write_table(
            &out.join("lifts.csv"),
            b',',
            "lift,start_s,end_s,peak_extension_nm,peak_lateral_flexion_nm,peak_twist_nm,peak_compression_n",
            a.lifts.len(),
            |t, i| {
                let l = &a.lifts[i];
                t.int(i as u64 + 1)
                    .num(secs(l.start_ns), 3)
                    .num(secs(l.end_ns), 3)
                    .num(l.peaks[0], 1)
                    .num(l.peaks[1], 1)
                    .num(l.peaks[2], 1)
                    .num(l.peaks[3], 0);
            },
        )
        }));
        if args.no_plot {
            // No stale plot of an earlier analysis beside these tables.
            let _ = std::fs::remove_file(out.join("l5s1.png"));
        } else {
            jobs.push(s.spawn(|| -> Result<()> {
                let l5s1 = L5S1Outputs::find(&model)?;
                let series = super::plot::Series {
                    time_s: rows.iter().map(|r| secs(r.time_ns)).collect(),
                    values: [
                        rows.iter().map(|r| r.named[l5s1.moments[0]]).collect(),
                        rows.iter().map(|r| r.named[l5s1.moments[1]]).collect(),
                        rows.iter().map(|r| r.named[l5s1.moments[2]]).collect(),
                        rows.iter().map(|r| r.compression_n).collect(),
                    ],
                };
                let name = args
                    .file
                    .file_name()
                    .map_or("session".into(), |n| n.to_string_lossy());
                super::plot::l5s1_png(
                    &out.join("l5s1.png"),
                    &format!(
                        "{name}: L5/S1 loads ({})",
                        if offline { "zero-phase" } else { "live filter" }
                    ),
                    &series,
                    &a.alerts,
                    t0,
                    &config.limits,
                )?;
                Ok(())
            }));
        }
        jobs.into_iter()
            .try_for_each(|j| j.join().expect("writer thread panicked"))
    })?;
    let written = written.elapsed().as_secs_f64();
    println!(
        "{}: {} frames ({} skipped), {} filtering, {:.0} frames/s through the pipeline",
        args.file.display(),
        frames.len(),
        a.skipped,
        if offline {
            "zero-phase (paper, 2.5 Hz)"
        } else {
            "live"
        },
        a.frames_per_s
    );
    println!(
        "wall time {:.2} s: reading {read_s:.2} s, pipeline {:.2} s, writing {written:.2} s",
        started.elapsed().as_secs_f64(),
        frames.len() as f64 / a.frames_per_s
    );
    println!(
        "{:>4} {:>9} {:>9} {:>14} {:>14} {:>10} {:>14}",
        "lift", "start s", "end s", "extension N m", "lateral N m", "twist N m", "compression N"
    );
    for (i, l) in a.lifts.iter().enumerate() {
        println!(
            "{:>4} {:>9.2} {:>9.2} {:>14.1} {:>14.1} {:>10.1} {:>14.0}",
            i + 1,
            secs(l.start_ns),
            secs(l.end_ns),
            l.peaks[0],
            l.peaks[1],
            l.peaks[2],
            l.peaks[3]
        );
    }
    if let Some((rmse, peak, n)) = a.truth_rmse {
        let share = if peak >= 1.0 {
            format!("{:.2} % of the true peak {peak:.1}", 100.0 * rmse[0] / peak)
        } else {
            "true peak below 1 N m".to_string()
        };
        println!(
            "against the session's truth ({n} frames): RMSE extension {:.2} N m ({share}), lateral flexion {:.2}, twist {:.2} N m, compression {:.0} N",
            rmse[0], rmse[1], rmse[2], rmse[3]
        );
    }
    let starts = a.alerts.iter().filter(|e| e.phase == Phase::Start).count();
    println!("{starts} alerts; results in {}", out.display());
    Ok(())
}
