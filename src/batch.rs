//! Offline inverse dynamics over recorded joint states.

use anyhow::Result;
use clap::Args;

#[derive(Debug, Clone, Args)]
pub struct DynamicsArgs {}
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {}
pub fn run_dynamics(_: &DynamicsArgs) -> Result<()> {
    anyhow::bail!("not yet")
}
pub fn run_demo(_: &DemoArgs) -> Result<()> {
    anyhow::bail!("not yet")
}
