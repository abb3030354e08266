//! `demcal serve` and `demcal token`.

use clap::Args;

#[derive(Args, Default)]
pub struct ServeArgs {}

#[derive(Args)]
pub struct TokenArgs {}

pub fn run(_args: ServeArgs) -> anyhow::Result<()> {
    anyhow::bail!("the job server is not built yet")
}

pub fn token(_args: TokenArgs) -> anyhow::Result<()> {
    anyhow::bail!("tokens are not built yet")
}
