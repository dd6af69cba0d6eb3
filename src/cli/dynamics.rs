//! `ergostream dynamics`: batch inverse dynamics, joint states CSV in, joint loads CSV out.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use super::BodyArgs;
use ergostream::analysis::joint_states;
use ergostream::support::files;

#[derive(Debug, Clone, Args)]
pub struct DynamicsArgs {
    /// Joint states CSV.
    #[arg(long, short)]
    pub input: PathBuf,
    /// Joint loads CSV to write.
    #[arg(long, short)]
    pub output: PathBuf,
    #[command(flatten)]
    pub body: BodyArgs,
    /// Mass carried in the hands, kg (0-500), where the input has no `load_kg` column.
    #[arg(long, default_value_t = 0.0)]
    pub load_kg: f64,
    /// Replace an existing output file.
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: &DynamicsArgs) -> Result<()> {
    joint_states::check_default_load(args.load_kg).context("--load-kg")?;
    let mut inputs = vec![args.input.as_path()];
    inputs.extend(args.body.model.as_deref());
    files::check_outputs(&inputs, &[&args.output], args.force)?;
    let model = args.body.build()?;
    let file = args.input.display().to_string();
    let input = std::fs::File::open(&args.input).with_context(|| format!("opening {file}"))?;
    let mut output = files::Output::create(&args.output)?;
    let report = joint_states::run(&model, input, &mut output, args.load_kg, &file)?;
    output.commit()?;
    for e in &report.skipped {
        if e.column.is_empty() {
            eprintln!("{file}:{}: skipped: {}", e.line, e.problem);
        } else {
            eprintln!("{file}:{}: column `{}`: skipped: {}", e.line, e.column, e.problem);
        }
    }
    eprintln!(
        "{} rows written to {}",
        report.rows_written,
        args.output.display()
    );
    if let Some(e) = &report.stopped {
        bail!("{e}: reading stopped there, the rows before it were written");
    }
    if !report.skipped.is_empty() {
        bail!("{} bad rows skipped (listed above)", report.skipped.len());
    }
    Ok(())
}
