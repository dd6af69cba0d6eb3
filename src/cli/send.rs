//! `ergostream send`: publish to the service's input topics from the command line
//! (what a scale, a station scanner or a supervisor's console would send).

use anyhow::Result;
use clap::{Args, Subcommand};
use ergostream_proto::{Control, HandLoad, Topic};

use super::IpcArgs;
use ergostream::ipc::{sleep_until, GatewayPublisher, StreamPublisher};
use ergostream::support::clock::monotonic_ns;
use iceoryx2::prelude::{ipc, Node, ZeroCopySend};

#[derive(Debug, Clone, Args)]
pub struct SendArgs {
    #[command(subcommand)]
    pub message: Message,
    #[arg(long, default_value_t = 1)]
    pub subject: u32,
    /// Keep the message available this long, s: the service reads its input topics
    /// with each IMU frame, and a message leaves with its sender.
    #[arg(long, default_value_t = 1.0)]
    pub linger: f64,
    /// Send on this gateway's input stream (a service run with `--gateway`) instead
    /// of the subject's own topic.
    #[arg(long, value_name = "NAME")]
    pub gateway: Option<String>,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

#[derive(Debug, Clone, Subcommand)]
pub enum Message {
    /// Ask the service to calibrate again at the subject's next still N-pose.
    Calibrate,
    /// The mass the subject now carries in both hands, kg (0: none), from now on.
    HandLoad { kg: f64 },
}

/// Sends `message` on `topic` of the subject (or of the gateway) and returns the
/// publisher, which must live while the message lingers.
fn publish<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    topic: Topic,
    subject: u32,
    gateway: Option<&str>,
    message: T,
) -> Result<Box<dyn std::any::Any>> {
    Ok(match gateway {
        Some(g) => {
            let p = GatewayPublisher::<T>::new(node, topic, g)?;
            p.send(&[message])?;
            eprintln!("sent to subject {subject} on gateway {g}");
            Box::new(p)
        }
        None => {
            let p = StreamPublisher::<T>::new(node, topic, subject)?;
            let n = p.send(&message)?;
            eprintln!("sent to subject {subject} ({n} receivers)");
            Box::new(p)
        }
    })
}

pub fn run(args: &SendArgs) -> Result<()> {
    let settings = args.ipc.settings()?;
    let node = settings.node(&format!("ergostream-send-{}", std::process::id()))?;
    anyhow::ensure!(
        (0.0..=3600.0).contains(&args.linger),
        "--linger {}: must be between 0 and 3600 s",
        args.linger
    );
    super::check_gateway(args.gateway.as_deref())?;
    let now = monotonic_ns();
    let _publisher: Box<dyn std::any::Any> = match args.message {
        Message::Calibrate => publish(
            &node,
            Topic::Control,
            args.subject,
            args.gateway.as_deref(),
            Control {
                timestamp_ns: now,
                subject_id: args.subject,
                command: Control::CALIBRATE,
            },
        )?,
        Message::HandLoad { kg } => {
            ergostream_proto::plausible::check_hand_load(kg)?;
            publish(
                &node,
                Topic::HandLoad,
                args.subject,
                args.gateway.as_deref(),
                HandLoad {
                    timestamp_ns: now,
                    subject_id: args.subject,
                    reserved: 0,
                    kg,
                },
            )?
        }
    };
    // Linger until the time is up or SIGINT/SIGTERM.
    let _ = sleep_until(
        &node,
        std::time::Instant::now() + std::time::Duration::from_secs_f64(args.linger),
    );
    Ok(())
}
