//! `ergostream bench service`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};

use ergostream::tools::bench::{run, BenchConfig, BenchRow};

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Generator (`replay --fan-out`), service and one subscriber of every subject's
    /// loads, each its own process: CPU per subject-frame, frames lost, latency and
    /// memory per subject count.
    Service(ServiceBenchArgs),
}

#[derive(Debug, Clone, Args)]
pub struct ServiceBenchArgs {
    /// Subject counts, comma-separated (each 1-1000).
    #[arg(long, value_delimiter = ',', default_value = "10,100")]
    pub subjects: Vec<u32>,
    /// Seconds of streaming per subject count.
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    /// Shared-memory prefix (each subject count adds its own suffix).
    #[arg(long, default_value = "ergostream_bench_")]
    pub prefix: String,
    /// Folder for the bench's session and configurations (default: a temporary one).
    #[arg(long, value_name = "DIR")]
    pub work_dir: Option<PathBuf>,
    /// Stream on each subject's own topics instead of through a gateway.
    #[arg(long)]
    pub per_subject: bool,
}

/// Seconds with late frames listed per subject count.
const LATE_SECONDS_SHOWN: usize = 12;

pub fn run_command(command: &BenchCommand) -> Result<()> {
    let BenchCommand::Service(args) = command;
    if let Some(&n) = args.subjects.iter().find(|n| !(1..=1000).contains(*n)) {
        bail!("--subjects {n}: each count must be between 1 and 1000");
    }
    if !(args.duration.is_finite() && (1.0..=3600.0).contains(&args.duration)) {
        bail!("--duration {}: must be between 1 and 3600 s", args.duration);
    }
    let temporary = tempfile::Builder::new()
        .prefix("ergostream-bench-")
        .tempdir()
        .context("a temporary folder")?;
    let config = BenchConfig {
        exe: std::env::current_exe().context("this program's path")?,
        subject_counts: args.subjects.clone(),
        duration_s: args.duration,
        prefix: args.prefix.clone(),
        work_dir: args
            .work_dir
            .clone()
            .unwrap_or_else(|| temporary.path().to_path_buf()),
        gateway: !args.per_subject,
    };
    println!(
        "{:>8} {:>6} {:>10} {:>10} {:>10} {:>10} | {:>7} {:>7} {:>7} {:>7} {:>6} | {:>7} {:>7} {:>7} | {:>6} {:>6} {:>6}",
        "subjects",
        "idle %",
        "sent",
        "service",
        "outputs",
        "loads rx",
        "gen µs",
        "svc µs",
        "sub µs",
        "pipe µs",
        "ratio",
        "p50 µs",
        "p99 µs",
        "max µs",
        "gen MB",
        "svc MB",
        "sub MB"
    );
    let print = |r: &BenchRow| {
        println!(
            "{:>8} {:>6.2} {:>10} {:>10} {:>10} {:>10} | {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>6.2} | {:>7.0} {:>7.0} {:>7.0} | {:>6.0} {:>6.0} {:>6.0}",
            r.subjects,
            r.idle_core_share * 100.0,
            r.sent,
            r.service_received,
            r.service_outputs,
            r.loads_received,
            r.generator_us,
            r.service_us,
            r.subscriber_us,
            r.pipeline_us,
            r.service_us / r.pipeline_us,
            r.latency_p50_us,
            r.latency_p99_us,
            r.latency_max_us,
            r.generator_mb,
            r.service_mb,
            r.subscriber_mb
        );
        if !r.late_seconds.is_empty() {
            let late: u64 = r.late_seconds.iter().map(|s| s.1).sum();
            let shown: Vec<String> = r
                .late_seconds
                .iter()
                .take(LATE_SECONDS_SHOWN)
                .map(|(s, n, max)| format!("{s} s: {n} (max {:.1} ms)", *max as f64 / 1000.0))
                .collect();
            let more = r.late_seconds.len().saturating_sub(LATE_SECONDS_SHOWN);
            println!(
                "{:>8} frames later than {} ms: {late} in {} of the stream's seconds; {}{}",
                "",
                ergostream::tools::bench::LATE_US / 1000,
                r.late_seconds.len(),
                shown.join(", "),
                if more > 0 {
                    format!(", and {more} more")
                } else {
                    String::new()
                }
            );
        }
    };
    run(&config, print)?;
    println!(
        "idle: the service's CPU over {idle} s with its subjects and no source, % of one core. \
         sent: IMU frames the generator published; service: those the service received; outputs: \
         its loads frames; loads rx: those the subscriber received. CPU per subject-frame sent \
         (generator: its own count while publishing; service and subscriber: during the stream); \
         pipe: the pipeline alone per frame on the same session in this process (what `cargo \
         bench --bench pipeline` measures); ratio: service / pipe. Latency: IMU frame sent -> its \
         loads received. Memory: peak resident set.",
        idle = ergostream::tools::bench::IDLE_S
    );
    Ok(())
}
