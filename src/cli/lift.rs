//! `ergostream lift`: a synthetic 10 kg lift through the Newton–Euler core at 100 Hz,
//! with the L5/S1 peaks set beside the primary paper's table 7.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;

use super::BodyArgs;
use ergostream::analysis::joint_states::StateWriter;
use ergostream::dynamics::{forward_kinematics, rnea, Data, Pose, State};
use ergostream::sim::tasks;
use ergostream::support::files;

#[derive(Debug, Clone, Args)]
pub struct LiftArgs {
    /// Lifting task (squat-symmetric-close, stoop-symmetric-far).
    #[arg(long, default_value = "squat-symmetric-close")]
    pub task: String,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate_hz: f64,
    /// Also write the joint states (input format of `ergostream dynamics`).
    #[arg(long, value_name = "FILE")]
    pub states: Option<PathBuf>,
    /// Replace an existing states file.
    #[arg(long, requires = "states")]
    pub force: bool,
    #[command(flatten)]
    pub body: BodyArgs,
}

/// The paper's table 7, "this study" rows: mean and SD of absolute peak L5/S1 moments,
/// N m (extension, lateral flexion, twist).
fn table_7(task: &str) -> Option<[(f64, f64); 3]> {
    match task {
        "squat-symmetric-close" => Some([(173.0, 20.0), (35.0, 13.0), (32.0, 11.0)]),
        "stoop-symmetric-far" => Some([(181.0, 23.0), (32.0, 11.0), (21.0, 13.0)]),
        _ => None,
    }
}

pub fn run(args: &LiftArgs) -> Result<()> {
    let model = args.body.build()?;
    let movement = tasks::task(&args.task).with_context(|| {
        format!(
            "unknown task `{}` (known: {})",
            args.task,
            tasks::TASKS.join(", ")
        )
    })?;
    anyhow::ensure!(
        args.rate_hz.is_finite() && args.rate_hz > 0.0,
        "--rate-hz must be positive"
    );
    let mut state = State::new(&model);
    let mut data = Data::new(&model);
    let mut writer = match &args.states {
        Some(p) => {
            let inputs: Vec<&Path> = args.body.model.as_deref().into_iter().collect();
            files::check_outputs(&inputs, &[p], args.force)?;
            Some(StateWriter::new(&model, files::Output::create(p)?)?)
        }
        None => None,
    };
    let names = ["l5s1_extension", "l5s1_lateral_flexion", "l5s1_twist"];
    let idx: Vec<usize> = names
        .iter()
        .map(|n| model.output_index(n).expect("paper model outputs"))
        .collect();
    let mut peaks = [(0.0f64, 0.0f64); 3];
    let mut lowest_palm = f64::INFINITY;
    let frames = (movement.duration_s() * args.rate_hz).round() as usize + 1;
    let mut busy = std::time::Duration::ZERO;
    for i in 0..frames {
        let t = i as f64 / args.rate_hz;
        movement.sample(&model, t, &mut state);
        let start = Instant::now();
        rnea(&model, &mut data, &state)?;
        busy += start.elapsed();
        for (k, &o) in idx.iter().enumerate() {
            if data.named[o].abs() > peaks[k].0.abs() {
                peaks[k] = (data.named[o], t);
            }
        }
        forward_kinematics(&model, &mut data, &state.q, &Pose::identity());
        lowest_palm = lowest_palm.min(data.world_from_frame[34].translation.y);
        if let Some(w) = writer.as_mut() {
            w.write(t, &state)?;
        }
    }
    if let Some(w) = writer {
        w.finish()?.commit()?;
    }
    println!(
        "task {} ({} frames at {} Hz, {:.1} kg load {:.1}-{:.1} s), model {}",
        movement.name,
        frames,
        args.rate_hz,
        movement.loads.first().map_or(0.0, |l| l.2),
        movement.loads.first().map_or(0.0, |l| l.0),
        movement.loads.first().map_or(0.0, |l| l.1),
        model.name
    );
    println!("lowest palm height {lowest_palm:.3} m");
    println!(
        "{:<22} {:>12} {:>8}   {:>16}",
        "L5/S1 absolute peak", "N m", "at s", "paper table 7"
    );
    for (k, n) in names.iter().enumerate() {
        let reference =
            table_7(movement.name).map_or("-".to_string(), |r| format!("{:.0} +- {:.0}", r[k].0, r[k].1));
        println!(
            "{:<22} {:>12.1} {:>8.2}   {:>16}",
            n,
            peaks[k].0.abs(),
            peaks[k].1,
            reference
        );
    }
    println!("(a synthetic symmetric lift: lateral flexion and twist stay near zero; the paper's come from real, imperfect movement)");
    println!(
        "inverse dynamics: {:.2} us per frame (mean over {frames} frames, wall clock)",
        busy.as_secs_f64() * 1e6 / frames as f64
    );
    if let Some(p) = &args.states {
        println!(
            "joint states written to {} (replay with `ergostream dynamics --input {} --output loads.csv`)",
            p.display(),
            p.display()
        );
    }
    Ok(())
}
