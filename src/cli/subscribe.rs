//! `ergostream subscribe`: print one topic of one subject as it arrives.

use std::io::Write;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use ergostream_proto::{
    AlertEvent, Control, CumulativeLoad, HandLoad, ImuFrame, JointFrame, LiftEvent, LoadFrame, ScoreFrame,
    SensorSite, Topic, TruthFrame, NAMED_ANGLES,
};
use iceoryx2::prelude::CallbackProgression;

use super::IpcArgs;
use ergostream::ingest::{run_gateway_stream, run_stream, FrameCheck, StreamEnd, StreamEvent};
use ergostream::ipc::{GatewaySubscriber, IpcError, StreamSubscriber};
use ergostream::support::clock::monotonic_ns;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Format {
    Table,
    Jsonl,
}

#[derive(Debug, Clone, Args)]
pub struct SubscribeArgs {
    /// imu, truth, joints, loads, alerts, cumulative, hand_load, control, scores or lifts.
    pub topic: String,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
    /// Read the subject's frames from gateway G's topic (every subject of the gateway
    /// in each sample) instead of the subject's own.
    #[arg(long, value_name = "G")]
    pub gateway: Option<String>,
    /// Exit after this many frames.
    #[arg(long)]
    pub count: Option<u64>,
    #[arg(long, value_enum, default_value = "table")]
    pub format: Format,
    /// At exit, report one-way latency (publish timestamp to receipt, same host).
    #[arg(long)]
    pub latency: bool,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

/// Latencies in ns, kept in a preallocated buffer.
struct Latencies(Vec<u64>);

impl Latencies {
    fn report(&mut self) -> String {
        let v = &mut self.0;
        if v.is_empty() {
            return "no frames".into();
        }
        v.sort_unstable();
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
        format!(
            "one-way latency over {} frames: p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            v.len(),
            q(0.5),
            q(0.99),
            q(1.0)
        )
    }
}

fn print_imu(out: &mut impl Write, f: &ImuFrame, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => {
            let w = &f.samples[SensorSite::Waist as usize];
            writeln!(
                out,
                "{:>8} {:>14.3} {:>2}/16  waist q ({:+.3} {:+.3} {:+.3} {:+.3})  acc ({:+7.3} {:+7.3} {:+7.3}) m/s^2  gyro ({:+6.3} {:+6.3} {:+6.3}) rad/s",
                f.sequence,
                f.timestamp_ns as f64 * 1e-9,
                f.valid_mask.count_ones(),
                w.orientation_wxyz[0],
                w.orientation_wxyz[1],
                w.orientation_wxyz[2],
                w.orientation_wxyz[3],
                w.free_acc_world[0],
                w.free_acc_world[1],
                w.free_acc_world[2],
                w.gyro_sensor[0],
                w.gyro_sensor[1],
                w.gyro_sensor[2]
            )
        }
    }
}

fn print_truth(out: &mut impl Write, f: &TruthFrame, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(
            out,
            "{:>8} {:>14.3}  load {:>5.1} kg  L5/S1 extension {:+8.2}  lateral {:+7.2}  twist {:+7.2} N m",
            f.sequence,
            f.timestamp_ns as f64 * 1e-9,
            f.hand_load_kg,
            f.named[0],
            f.named[1],
            f.named[2]
        ),
    }
}

fn jsonl<T: serde::Serialize>(out: &mut impl Write, f: &T) -> std::io::Result<()> {
    writeln!(out, "{}", serde_json::to_string(f).expect("frames serialize"))
}

/// `f.named` of the wire angle `name`, degrees, to 0.1 (`0.0`, never `-0.0`).
fn degrees(f: &JointFrame, name: &str) -> f64 {
    let k = NAMED_ANGLES
        .iter()
        .position(|n| *n == name)
        .expect("a wire angle");
    let d = (f.named[k].to_degrees() * 10.0).round() / 10.0;
    if d == 0.0 {
        0.0
    } else {
        d
    }
}

/// The angles of both sides `subscribe joints` shows: (label, name without the side).
const SIDES_SHOWN: [(&str, &str); 5] = [
    ("shoulder flexion", "shoulder_flexion"),
    ("abduction", "shoulder_abduction"),
    ("elbow", "elbow_flexion"),
    ("hip", "hip_flexion"),
    ("knee", "knee_flexion"),
];

fn print_joints(out: &mut impl Write, f: &JointFrame, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => {
            write!(
                out,
                "{:>8} {:>14.3}  delay {:>4.0} ms  flags {:#04x}  L5/S1 flexion {:+6.1} lateral {:+6.1} rotation {:+6.1}  neck flexion {:+6.1}",
                f.sequence,
                f.estimate_time_ns as f64 * 1e-9,
                f.delay_ns as f64 * 1e-6,
                f.flags,
                degrees(f, "l5s1_flexion"),
                degrees(f, "l5s1_lateral_flexion"),
                degrees(f, "l5s1_axial_rotation"),
                degrees(f, "neck_flexion"),
            )?;
            for (label, name) in SIDES_SHOWN {
                write!(
                    out,
                    "  {label} {:+6.1} {:+6.1}",
                    degrees(f, &format!("right_{name}")),
                    degrees(f, &format!("left_{name}"))
                )?;
            }
            writeln!(out)
        }
    }
}

fn print_loads(out: &mut impl Write, f: &LoadFrame, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(
            out,
            "{:>8} {}  flags {:#04x}",
            f.sequence,
            ergostream::service::describe::describe_loads(f),
            f.flags
        ),
    }
}

fn print_alert(out: &mut impl Write, f: &AlertEvent, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(out, "{}", ergostream::service::describe::describe_alert(f)),
    }
}

fn print_cumulative(out: &mut impl Write, f: &CumulativeLoad, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(
            out,
            "{:>14.3}  {} frames  {} lifts  extension impulse {:.0} N m s  {:.1} s above warning  peaks {:.0} N m / {:.0} N",
            f.timestamp_ns as f64 * 1e-9,
            f.frames,
            f.lifts,
            f.extension_impulse_nms,
            f.seconds_above_warning,
            f.peak_extension_nm,
            f.peak_compression_n
        ),
    }
}

fn print_scores(out: &mut impl Write, f: &ScoreFrame, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(
            out,
            "{:>8} {}",
            f.sequence,
            ergostream::service::describe::describe_scores(f)
        ),
    }
}

fn print_lift(out: &mut impl Write, f: &LiftEvent, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(out, "{}", ergostream::service::describe::describe_lift(f)),
    }
}

fn print_hand_load(out: &mut impl Write, f: &HandLoad, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(out, "{:>14.3}  {:.2} kg", f.timestamp_ns as f64 * 1e-9, f.kg),
    }
}

fn print_control(out: &mut impl Write, f: &Control, format: Format) -> std::io::Result<()> {
    match format {
        Format::Jsonl => jsonl(out, f),
        Format::Table => writeln!(
            out,
            "{:>14.3}  command {}",
            f.timestamp_ns as f64 * 1e-9,
            f.command
        ),
    }
}

fn header(topic: Topic, format: Format) {
    if let Format::Table = format {
        match topic {
            Topic::Imu => println!(
                "{:>8} {:>14} {:>5}  (waist sensor)",
                "sequence", "time s", "valid"
            ),
            Topic::Joints => println!(
                "{:>8} {:>14}  named joint angles, deg (flexion, abduction, internal rotation +; L5/S1 and neck bent and turned to the right +; both sides right then left; all 38 in rad with --format jsonl)",
                "sequence", "time s"
            ),
            Topic::Truth | Topic::Loads => println!("{:>8} {:>14}", "sequence", "time s"),
            _ => {}
        }
    }
}

pub fn run(args: &SubscribeArgs) -> Result<()> {
    let Some(topic) = Topic::parse(&args.topic) else {
        let known: Vec<&str> = Topic::ALL.iter().map(|t| t.name()).collect();
        bail!("unknown topic `{}` (known: {})", args.topic, known.join(", "));
    };
    super::check_gateway(args.gateway.as_deref())?;
    let settings = args.ipc.settings()?;
    let node = settings.node(&format!("ergostream-subscribe-{}", std::process::id()))?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut received: u64 = 0;
    let mut rejected: u64 = 0;
    let mut latencies = Latencies(Vec::with_capacity(if args.latency { 1 << 20 } else { 0 }));
    let mut check = FrameCheck::default();
    let mut write_error = None;
    let count = args.count.unwrap_or(u64::MAX);
    let subject = args.subject;
    header(topic, args.format);
    let status = |what: &str| eprintln!("subject {subject}: {} {what}", args.topic);
    macro_rules! handle {
        ($event:expr, $print:expr, $stamp:expr, $validate:expr) => {{
            let event = $event;
            match event {
                StreamEvent::Live => status("source live"),
                StreamEvent::Lost => {
                    status("source lost (no frame for 250 ms)");
                    let _ = out.flush();
                }
                StreamEvent::Died => {
                    status("source died (publisher process gone)");
                    check.source_reset();
                }
                StreamEvent::Frame(f) | StreamEvent::History(f) => {
                    let now = monotonic_ns();
                    let fresh = matches!(event, StreamEvent::Frame(_));
                    if let Err(reason) = $validate(f) {
                        rejected += 1;
                        // The first few, then one in a hundred: a broken source must not
                        // flood the terminal.
                        if rejected <= 5 || rejected.is_multiple_of(100) {
                            eprintln!(
                                "subject {subject}: frame stamped {} ns rejected ({rejected} so far): {reason}",
                                $stamp(f)
                            );
                        }
                        return Ok(CallbackProgression::Continue);
                    }
                    if fresh && args.latency && latencies.0.len() < latencies.0.capacity() {
                        latencies.0.push(now.saturating_sub($stamp(f)));
                    }
                    if let Err(e) = $print(&mut out, f, args.format) {
                        write_error = Some(e);
                        return Ok(CallbackProgression::Stop);
                    }
                    received += 1;
                    if received >= count {
                        return Ok(CallbackProgression::Stop);
                    }
                }
            }
            Ok(CallbackProgression::Continue)
        }};
    }
    // One subject's stream: its own topic, or its frames in a gateway's.
    macro_rules! stream {
        ($ty:ty, $on:expr) => {{
            match &args.gateway {
                Some(g) => {
                    let sub = GatewaySubscriber::<$ty>::new(&node, topic, g)?;
                    status(&format!("subscribed, waiting for frames on gateway `{g}`"));
                    run_gateway_stream(&node, &sub, subject, $on)?
                }
                None => {
                    let sub = StreamSubscriber::<$ty>::new(&node, topic, subject)?;
                    status("subscribed, waiting for frames");
                    run_stream(&node, &sub, None, $on)?
                }
            }
        }};
    }
    // Topics without ingest checks.
    macro_rules! plain {
        ($ty:ty, $print:expr, $stamp:expr) => {{
            stream!($ty, |ev| -> Result<_, IpcError> {
                handle!(ev, $print, $stamp, |_f: &$ty| Ok::<(), String>(()))
            })
        }};
    }
    let end = match topic {
        Topic::Imu => stream!(ImuFrame, |ev| -> Result<_, IpcError> {
            handle!(ev, print_imu, |f: &ImuFrame| f.timestamp_ns, |f: &ImuFrame| {
                if f.sequence == 0 {
                    check.source_reset();
                }
                check.check(f)
            })
        }),
        Topic::Truth => plain!(TruthFrame, print_truth, |f: &TruthFrame| f.timestamp_ns),
        Topic::Joints => plain!(JointFrame, print_joints, |f: &JointFrame| f.timestamp_ns),
        Topic::Loads => plain!(LoadFrame, print_loads, |f: &LoadFrame| f.timestamp_ns),
        Topic::Alerts => plain!(AlertEvent, print_alert, |f: &AlertEvent| f.start_ns),
        Topic::Cumulative => plain!(CumulativeLoad, print_cumulative, |f: &CumulativeLoad| f
            .timestamp_ns),
        Topic::HandLoad => plain!(HandLoad, print_hand_load, |f: &HandLoad| f.timestamp_ns),
        Topic::Control => plain!(Control, print_control, |f: &Control| f.timestamp_ns),
        Topic::Scores => plain!(ScoreFrame, print_scores, |f: &ScoreFrame| f.estimate_time_ns),
        Topic::Lifts => plain!(LiftEvent, print_lift, |f: &LiftEvent| f.end_ns),
    };
    out.flush()?;
    if let Some(e) = write_error {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            return Err(e.into());
        }
    }
    let c = check.counts;
    eprintln!(
        "{received} frames received{}{}",
        if matches!(topic, Topic::Imu) {
            format!(
                " ({} accepted, {} rejected, {} lost in gaps, {} missing samples, {} restarts)",
                c.accepted, c.rejected, c.lost, c.missing_samples, c.restarts
            )
        } else {
            String::new()
        },
        if end == StreamEnd::Signal {
            "; stopped by signal"
        } else {
            ""
        }
    );
    if args.latency {
        eprintln!("{}", latencies.report());
    }
    Ok(())
}
