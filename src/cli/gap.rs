//! `demcal gap` and `demcal synth`.

use clap::Args;

#[derive(Args)]
pub struct GapArgs {}

#[derive(Args)]
pub struct SynthArgs {}

pub fn run(_args: GapArgs) -> anyhow::Result<()> {
    anyhow::bail!("demcal gap is not built yet")
}

pub fn synth(_args: SynthArgs) -> anyhow::Result<()> {
    anyhow::bail!("demcal synth is not built yet")
}
