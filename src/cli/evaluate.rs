//! `ergostream evaluate`: arguments, and the report printed as a table or JSON.

use anyhow::{bail, Result};
use clap::Args;

use super::run::{HeadingsArg, RootArg};
use super::simulate::{parse_layout, HeadingArgs, NoiseArg};
use super::BodyArgs;
use ergostream::model::layout::SensorLayout;
use ergostream::pipeline::heading::DEFAULT_HEADING_MODE;
use ergostream::pipeline::{filter_choice, DEFAULT_FILTER, DEFAULT_ROOT, FILTERS};
use ergostream::sim::suit::Noise;
use ergostream::tools::evaluate::{evaluate, EvaluateConfig, Report};

#[derive(Debug, Clone, Args)]
pub struct EvaluateArgs {
    /// Movement (see `simulate --task`).
    #[arg(long, default_value = "squat-symmetric-close")]
    pub task: String,
    #[arg(long, value_enum, default_value = "typical")]
    pub noise: NoiseArg,
    /// paper, butterworth-fast or sg-gyro.
    #[arg(long, default_value = DEFAULT_FILTER)]
    pub filter: String,
    /// Where the Newton–Euler pass starts: the right foot (every joint) or the pelvis
    /// (from L5/S1 up, top-down).
    #[arg(long, value_enum, default_value = DEFAULT_ROOT.name())]
    pub root: RootArg,
    /// How the pipeline takes the sensors' headings: as reported (shared), or each
    /// estimated from the motion relative to the pelvis sensor's.
    #[arg(long, value_enum, default_value = DEFAULT_HEADING_MODE.name())]
    pub headings: HeadingsArg,
    /// Repetitions of the task.
    #[arg(long, default_value_t = 1)]
    pub repetitions: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Mass carried in the lifting tasks, kg.
    #[arg(long, default_value_t = 10.0)]
    pub load_kg: f64,
    /// The sensors the simulated suit wears: full, lower-body, upper-body, trunk, or
    /// sensor names separated by commas; the joints without a sensor are assumed (held
    /// at the N-pose) while they move in the truth.
    #[arg(long, default_value = "full", value_parser = parse_layout)]
    pub layout: SensorLayout,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub heading_errors: HeadingArgs,
    #[command(flatten)]
    pub body: BodyArgs,
}

impl EvaluateArgs {
    /// The library's description of the evaluation these arguments ask for.
    pub fn config(&self) -> Result<EvaluateConfig> {
        let Some(filter) = filter_choice(&self.filter) else {
            let names: Vec<&str> = FILTERS.iter().map(|f| f.name).collect();
            bail!("unknown filter `{}` (known: {})", self.filter, names.join(", "));
        };
        Ok(EvaluateConfig {
            task: self.task.clone(),
            noise: match self.noise {
                NoiseArg::None => Noise::None,
                NoiseArg::Typical => Noise::Typical,
            },
            filter,
            root: self.root.root(),
            repetitions: self.repetitions,
            seed: self.seed,
            load_kg: self.load_kg,
            body: self.body.spec()?,
            layout: self.layout,
            heading_errors: self.heading_errors.errors(),
            headings: self.headings.mode(),
        })
    }
}

/// Prints `report` as a table.
pub fn print(report: &Report) {
    println!(
        "{} | filter {} ({:.1} ms delay) | root {} | noise {} | layout {} | {} frames",
        report.task,
        report.filter,
        report.filter_delay_ms,
        report.root,
        report.noise,
        report.layout,
        report.frames
    );
    if !report.assumed_joints.is_empty() {
        println!(
            "assumed joints (no sensor; held at the N-pose): {}",
            report.assumed_joints.join(", ")
        );
    }
    println!(
        "raw joint-angle error of the sensed joints (before filtering): max {:.2e} rad; calibration heading error {:+.2} deg",
        report.raw_angle_max_error_rad, report.calibration_heading_error_deg
    );
    println!(
        "sensor headings relative to the pelvis sensor's at the end, true / estimated ({}), deg:",
        report.headings
    );
    for h in &report.relative_headings {
        println!("  {:<16} {:7.2} {:7.2}", h.sensor, h.true_deg, h.estimated_deg);
    }
    println!("filtered joint-angle RMSE, deg:");
    for (name, rmse) in &report.joint_angle_rmse_rad {
        let assumed = if report.assumed_joints.contains(name) {
            " (assumed)"
        } else {
            ""
        };
        println!("  {name:<16} {:8.3}{assumed}", rmse.to_degrees());
    }
    println!(
        "{:<16} {:>9} {:>11} {:>10} {:>10} {:>10} {:>10}",
        "L5/S1", "RMSE", "peak error", "true max", "est. max", "true min", "est. min"
    );
    for a in &report.l5s1 {
        println!(
            "  {:<14} {:9.2} {:11.2} {:10.1} {:10.1} {:10.1} {:10.1}",
            a.name, a.rmse, a.peak_error, a.true_peak, a.estimated_peak, a.true_min, a.estimated_min
        );
    }
    println!(
        "extension RMSE: {}; alerts: {} true, {} raised; onset delay {}",
        report
            .extension_rmse_fraction
            .map_or("n/a (true peak below 1 N m)".to_string(), |f| format!(
                "{:.2} % of the true peak",
                f * 100.0
            )),
        report.alerts_true,
        report.alerts_raised,
        if report.alert_onset_ms.is_empty() {
            "n/a".to_string()
        } else {
            let max = report.alert_onset_ms.iter().copied().fold(f64::MIN, f64::max);
            let mean = report.alert_onset_ms.iter().sum::<f64>() / report.alert_onset_ms.len() as f64;
            format!("mean {mean:.0} ms, max {max:.0} ms")
        }
    );
    if !report.lifts.is_empty() {
        println!("NIOSH lifts (measured / true; H, V in cm, A in deg; RWL kg):");
        let li = |v: Option<f64>| v.map_or("beyond range".to_string(), |v| format!("{v:.2}"));
        for l in &report.lifts {
            for (end, m, t, rwl, index) in [
                ("origin", &l.origin, &l.true_origin, l.rwl_origin_kg, l.li_origin),
                (
                    "destination",
                    &l.destination,
                    &l.true_destination,
                    l.rwl_destination_kg,
                    l.li_destination,
                ),
            ] {
                println!(
                    "  {:6.2} s {end:<11} H {:5.1} / {:5.1}  V {:5.1} / {:5.1}  A {:5.1} / {:5.1}  RWL {:5.2}  LI {}",
                    if end == "origin" { l.start_s } else { l.end_s },
                    m.h_cm,
                    t.h_cm,
                    m.v_cm,
                    t.v_cm,
                    m.a_deg,
                    t.a_deg,
                    rwl,
                    li(index)
                );
            }
            println!(
                "           load {:.1} kg, F {:.2} lifts/min",
                l.load_kg, l.frequency_per_min
            );
        }
    }
}

pub fn run(args: &EvaluateArgs) -> Result<()> {
    let report = evaluate(&args.config()?)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print(&report);
    }
    Ok(())
}
