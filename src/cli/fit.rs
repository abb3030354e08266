//! `demcal fit`.

use clap::Args;

#[derive(Args)]
pub struct FitArgs {}

pub fn run(_args: FitArgs) -> anyhow::Result<()> {
    anyhow::bail!("demcal fit is not built yet")
}
