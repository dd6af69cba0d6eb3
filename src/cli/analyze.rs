//! `ergostream analyze`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;

use super::interchange::RecordingArgs;
use super::run::{HeadingsArg, RootArg};
use super::BodyArgs;
use ergostream::analysis::analyze::{analyze, Filtering};
use ergostream::analysis::calibration::{for_layout, stated, survey, GivenCalibration};
use ergostream::analysis::outputs;
use ergostream::ergo::format;
use ergostream::ergo::format::StatedNPose;
use ergostream::pipeline::calibrate::Calibration;
use ergostream::pipeline::ergonomics::LiftScore;
use ergostream::pipeline::recording_run::FrameScreen;
use ergostream::pipeline::{PipelineConfig, Root};
use ergostream::scores::niosh::WorkDuration;

#[derive(Debug, Clone, Args)]
pub struct AnalyzeArgs {
    /// Session file (`.ergo`), or any recording `import` reads (imported on the way).
    pub file: PathBuf,
    #[command(flatten)]
    pub recording: RecordingArgs,
    /// The live (causal) filter instead of the zero-phase one.
    #[arg(long, conflicts_with = "offline")]
    pub live: bool,
    /// Zero-phase filtering of the paper's Butterworth (the default).
    #[arg(long)]
    pub offline: bool,
    /// Output folder (default: next to the file, `<name>_analysis`); the files of an
    /// earlier analysis there are replaced.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Service configuration (TOML): its limits for the session's subject apply, and
    /// with `--live` its filter.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Where the Newton–Euler pass starts (overrides the configuration's `root`).
    #[arg(long, value_enum)]
    pub root: Option<RootArg>,
    /// How the sensors' headings are taken (overrides the configuration's
    /// `headings`).
    #[arg(long, value_enum)]
    pub headings: Option<HeadingsArg>,
    /// The sensor-to-segment calibration: `n-pose` (the session's first still N-pose:
    /// offline anywhere in it, every frame analysed; with `--live` as it comes),
    /// `stated` (the N-pose the recording's own system calibrated with: MVNX), or
    /// another session or recording of the same suit as worn (its first still N-pose;
    /// `./stated` for a file of that name). Default: the session's N-pose, else the
    /// stated one.
    #[arg(long, value_name = "WHERE")]
    pub calibration: Option<String>,
    /// No PNG plot.
    #[arg(long)]
    pub no_plot: bool,
    /// Also write `report.html`: plots, per-lift peaks, alerts, layout and calibration
    /// facts and this command, in one self-contained page (offline, printable).
    #[arg(long)]
    pub html: bool,
    #[command(flatten)]
    pub body: BodyArgs,
}

pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args
            .file
            .file_stem()
            .map_or("session".into(), |s| s.to_string_lossy().into_owned());
        args.file.with_file_name(format!("{stem}_analysis"))
    });
    let mut inputs = vec![args.file.as_path()];
    inputs.extend(args.config.as_deref());
    inputs.extend(args.body.model.as_deref());
    outputs::check(&out, &inputs)?;
    let model = args.body.build()?;
    let started = Instant::now();
    let session = args.recording.session(&args.file, 1)?;
    let mut reader = format::open(session.path())?;
    let offline = !args.live;
    let service = match &args.config {
        Some(p) => ergostream::service::ServiceConfig::load(p)?,
        None => ergostream::service::ServiceConfig::default(),
    };
    let config = PipelineConfig {
        rate_hz: reader.header.rate_hz,
        limits: service.limits_for(reader.header.subject_id),
        filter: ergostream::pipeline::filter_choice(&service.filter).context("filter")?,
        root: match args.root {
            Some(r) => r.root(),
            None => service.root_choice()?,
        },
        headings: match args.headings {
            Some(h) => h.mode(),
            None => service.heading_mode()?,
        },
        ..PipelineConfig::default()
    };
    let name = args
        .file
        .file_name()
        .map_or("session".into(), |n| n.to_string_lossy().into_owned());
    let filter_name = if offline {
        "zero-phase (paper, 2.5 Hz)"
    } else {
        "live"
    };
    let report = args.html.then(|| {
        let h = &reader.header;
        let limit = |q: ergostream::pipeline::monitor::Quantity| {
            let l = config.limits.levels(q);
            let f = |v: Option<f64>| v.map_or("none".to_string(), |v| format!("{v} {}", q.unit()));
            format!("warning {}, critical {}", f(l.warning), f(l.critical))
        };
        use ergostream::pipeline::monitor::Quantity;
        outputs::ReportSpec {
            title: format!("{name}: L5/S1 loads"),
            command: command_line(),
            facts: vec![
                ("session".into(), args.file.display().to_string()),
                (
                    "subject".into(),
                    format!("{} (profile {})", h.subject_id, h.subject_profile),
                ),
                ("recorded".into(), utc(h.start_unix_ns)),
                ("source".into(), h.source.clone()),
                ("rate".into(), format!("{} Hz", h.rate_hz)),
                ("sensor layout".into(), h.sensor_layout.join(", ")),
                ("model".into(), model.name.clone()),
                ("filtering".into(), filter_name.into()),
                ("Newton-Euler root".into(), config.root.name().into()),
                ("headings".into(), config.headings.name().into()),
                ("compression levels".into(), limit(Quantity::Compression)),
                ("extension levels".into(), limit(Quantity::Extension)),
                ("lateral flexion levels".into(), limit(Quantity::LateralFlexion)),
                ("twist levels".into(), limit(Quantity::Twist)),
            ],
        }
    });
    let plot = (!args.no_plot || args.html).then(|| outputs::Plot {
        title: format!(
            "{name}: L5/S1 loads ({})",
            if offline { "zero-phase" } else { "live filter" }
        ),
        limits: config.limits,
        png: !args.no_plot,
        report,
    });
    let filtering = if offline {
        Filtering::ZeroPhase
    } else {
        Filtering::Live
    };
    let given = given_calibration(args, &model, session.path(), config, offline)?;
    if let Some(g) = &given {
        println!("calibration: {}", g.described);
    }
    let described = given.as_ref().map(|g| g.described.clone());
    let mut a = analyze(
        &model,
        &mut reader,
        config,
        filtering,
        given.map(|g| g.calibration),
        |t0| outputs::Writer::create(&out, &model, t0, plot),
    )
    .with_context(|| format!("analysing {}", args.file.display()))?;
    if let Some(d) = &a.damage {
        eprintln!("warning: {d}; analysed the records before it");
    }
    if a.derived_rates && !offline {
        eprintln!(
            "warning: {}: angular rates derived from orientations (an imported table): the live \
             filter takes them as measured and their noise reaches the loads; --offline is the \
             analysis for such data",
            args.file.display()
        );
    }
    if a.base_signals_lacking > 0 {
        // The outputs are not committed: dropping the writer leaves the folder as it was.
        bail!(
            "{}: --root {} needs the {} sensor's free acceleration, which {} of {} frames lack \
             (imported without it); --root {} takes the stance foot as not accelerating",
            args.file.display(),
            config.root.name(),
            config.root.site().name(),
            a.base_signals_lacking,
            a.frames,
            Root::RightFoot.name()
        );
    }
    let Some(writer) = a.sink.take() else {
        if a.frames == 0 {
            bail!("{}: no IMU frames", args.file.display());
        }
        let absent: Vec<&str> = a
            .layout
            .sites()
            .filter(|s| a.seen_sensors & (1 << *s as u32) == 0)
            .map(|s| s.name())
            .collect();
        if !absent.is_empty() {
            bail!(
                "{}: no output: sensors of the session's layout never present in a frame the checks accept: {} (calibration needs every sensor of the layout {}){}",
                args.file.display(),
                absent.join(", "),
                a.layout,
                rejections(&a.screen)
            );
        }
        bail!(
            "{}: no output: no still N-pose of {} s to calibrate from, and no stated one: give \
             --calibration OTHER, another session of the same suit as worn{}",
            args.file.display(),
            config.stillness.hold_s,
            rejections(&a.screen)
        );
    };
    let t0 = a.first_frame_ns.unwrap_or(0);
    let secs = |t: u64| t.saturating_sub(t0) as f64 * 1e-9;
    let late_facts = vec![
        (
            "frames".to_string(),
            format!(
                "{} read, {} rejected by the frame checks",
                a.frames,
                a.screen.rejected()
            ),
        ),
        (
            "calibration".to_string(),
            match (described, a.calibration) {
                (Some(d), _) => d,
                (None, Some((t, heading))) => format!(
                    "this session's still N-pose ending at {:.2} s, as it came; heading {:.1} deg",
                    secs(t),
                    heading.to_degrees()
                ),
                (None, None) => "none".into(),
            },
        ),
        (
            "assumed joints".to_string(),
            if a.assumed_joints.is_empty() {
                "none (every segment has a sensor)".into()
            } else {
                format!("{} (no sensor; held at the N-pose)", a.assumed_joints.join(", "))
            },
        ),
        (
            "lifts, alerts".to_string(),
            format!("{} lifts, {} alerts", a.lifts.len(), a.alert_starts),
        ),
    ];
    let written = writer.finish(&a.lifts, &a.time_at_level, late_facts)?;
    println!(
        "{}: {} frames ({} skipped), {} filtering, {:.0} frames/s through the pipeline",
        args.file.display(),
        a.frames,
        a.screen.rejected(),
        filter_name,
        a.frames_per_s()
    );
    if !a.assumed_joints.is_empty() {
        println!(
            "sensor layout {}; assumed joints (no sensor; held at the N-pose): {}",
            a.layout,
            a.assumed_joints.join(", ")
        );
    }
    if a.screen.rejected() > 0 {
        println!("  {}", a.screen);
        for o in &a.screen.offenders {
            println!("    {o}");
        }
    }
    println!(
        "wall time {:.2} s: reading {:.2} s, pipeline {:.2} s, writing {written:.2} s (alongside, on its own thread)",
        started.elapsed().as_secs_f64(),
        a.reading_s,
        a.pipeline_s,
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
    let scored: Vec<(usize, &LiftScore)> = a
        .lifts
        .iter()
        .enumerate()
        .filter_map(|(i, l)| l.niosh.as_ref().map(|n| (i + 1, n)))
        .collect();
    if !scored.is_empty() {
        println!(
            "NIOSH (revised lifting equation, {} coupling, {} work):",
            format!("{:?}", config.ergonomics.coupling).to_lowercase(),
            match config.ergonomics.work_duration {
                WorkDuration::UpTo1Hour => "short (<= 1 h)",
                WorkDuration::UpTo2Hours => "moderate (<= 2 h)",
                WorkDuration::UpTo8Hours => "long (<= 8 h)",
            }
        );
        println!(
            "{:>4} {:>7} {:>8} {:>22} {:>22} {:>7} {:>9} {:>9} {:>7}",
            "lift",
            "load kg",
            "F /min",
            "origin H V A",
            "destination H V A",
            "D cm",
            "RWL o kg",
            "RWL d kg",
            "LI"
        );
        for (i, n) in scored {
            let r = &n.result;
            println!(
                "{:>4} {:>7.1} {:>8.2} {:>8.1} {:>6.1} {:>6.1} {:>8.1} {:>6.1} {:>6.1} {:>7.1} {:>9.2} {:>9.2} {:>7}",
                i,
                n.load_kg,
                n.frequency_per_min,
                n.origin.h_m * 100.0,
                n.origin.v_m * 100.0,
                n.origin.a_deg,
                n.destination.h_m * 100.0,
                n.destination.v_m * 100.0,
                n.destination.a_deg,
                r.d,
                r.origin.rwl,
                r.destination.rwl,
                n.lifting_index()
                    .map_or("beyond".to_string(), |li| format!("{li:.2}"))
            );
        }
    }
    let t = &a.time_at_level;
    let total = |v: &[f64], nm: f64| (v.iter().sum::<f64>() + nm).max(1e-9);
    let share = |v: f64, total: f64| format!("{:.0} %", 100.0 * v / total);
    let (rt, bt) = (
        total(&t.rula_s, t.rula_not_measured_s),
        total(&t.reba_s, t.reba_not_measured_s),
    );
    if a.score_samples > 0 {
        println!(
            "time at RULA action levels 1-4: {}; not measured {}",
            t.rula_s.map(|v| share(v, rt)).join(", "),
            share(t.rula_not_measured_s, rt)
        );
        println!(
            "time at REBA action levels 0-4: {}; not measured {}",
            t.reba_s.map(|v| share(v, bt)).join(", "),
            share(t.reba_not_measured_s, bt)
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
    println!("{} alerts; results in {}", a.alert_starts, out.display());
    Ok(())
}

/// This process's command line, each argument quoted where a shell would need it.
fn command_line() -> String {
    std::env::args()
        .map(|a| {
            if !a.is_empty()
                && a.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@".contains(&b))
            {
                a
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// `ns` since the Unix epoch as a UTC date and time (`2026-03-01 14:05:09 UTC`).
fn utc(ns: u64) -> String {
    let s = ns / 1_000_000_000;
    let (days, rem) = ((s / 86_400) as i64, s % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// What the frame checks rejected, for a message that would otherwise blame the data
/// that was left: `; 3 of 60 frames rejected ...; first: frame 4 (...): ...`.
fn rejections(screen: &FrameScreen) -> String {
    match screen.offenders.first() {
        Some(first) => format!("; {screen}; first: {first}"),
        None => String::new(),
    }
}

/// The calibration `--calibration` names (see [`AnalyzeArgs::calibration`]); `None`:
/// the live pipeline's, at the first still N-pose as it comes.
fn given_calibration(
    args: &AnalyzeArgs,
    model: &ergostream::model::Model,
    session: &std::path::Path,
    config: PipelineConfig,
    offline: bool,
) -> Result<Option<GivenCalibration>> {
    let mut reader = format::open(session)?;
    let layout = reader.header.layout()?;
    let t0 = first_frame_ns(session)?;
    let file = args.file.display().to_string();
    let n_pose_here = |c: Calibration, whose: &str| GivenCalibration {
        described: format!(
            "{whose} still N-pose ending at {:.2} s; heading {:.1} deg",
            c.timestamp_ns.saturating_sub(t0) as f64 * 1e-9,
            c.heading_rad.to_degrees()
        ),
        calibration: c,
    };
    let stated_here = |n: &StatedNPose| -> Result<GivenCalibration> {
        let c = stated(model, n, layout).with_context(|| format!("{file}: --calibration stated"))?;
        Ok(GivenCalibration {
            described: format!(
                "the recording's own ({}); heading {:.1} deg",
                n.source,
                c.heading_rad.to_degrees()
            ),
            calibration: c,
        })
    };
    let choice = args.calibration.as_deref();
    let here = survey(model, &mut reader, layout, config);
    match choice {
        None | Some("n-pose") => match (here.n_pose, here.stated) {
            (Some(_), _) if !offline => Ok(None),
            (Some(c), _) => Ok(Some(n_pose_here(c, "this session's"))),
            (None, Some(n)) if choice.is_none() => stated_here(&n).map(Some),
            (None, _) => Ok(None),
        },
        Some("stated") => match &here.stated {
            Some(n) => stated_here(n).map(Some),
            None => bail!(
                "{file}: --calibration stated: the recording states no N-pose (MVNX imports \
                 carry MVN's)"
            ),
        },
        Some(other) => {
            let other_path = std::path::Path::new(other);
            let lent = RecordingArgs::default().session(other_path, 1)?;
            let mut r = format::open(lent.path())?;
            let its_layout = r.header.layout()?;
            let t0 = first_frame_ns(lent.path())?;
            let found = survey(model, &mut r, its_layout, config);
            let Some(c) = found.n_pose else {
                bail!(
                    "--calibration {other}: no still N-pose of {} s in it{}",
                    config.stillness.hold_s,
                    found
                        .damage
                        .map_or(String::new(), |d| format!(" (read up to: {d})"))
                );
            };
            let c = for_layout(&c, layout).map_err(|s| {
                anyhow::anyhow!(
                    "--calibration {other}: its N-pose does not calibrate sensor `{}` of {file}'s layout",
                    s.name()
                )
            })?;
            Ok(Some(GivenCalibration {
                described: format!(
                    "the still N-pose of {other} ending at {:.2} s (its mountings; no gyroscope biases); heading {:.1} deg",
                    c.timestamp_ns.saturating_sub(t0) as f64 * 1e-9,
                    c.heading_rad.to_degrees()
                ),
                calibration: c,
            }))
        }
    }
}

/// Sensor time of a session's first IMU frame, ns (0 without one).
fn first_frame_ns(session: &std::path::Path) -> Result<u64> {
    let mut r = format::open(session)?;
    while let Some(record) = r.next_record() {
        if let format::Record::Imu(f) = record? {
            return Ok(f.timestamp_ns);
        }
    }
    Ok(0)
}
