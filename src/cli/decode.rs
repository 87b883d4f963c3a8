//! `tvgw decode`.

use std::process::ExitCode;

/// Arguments of `tvgw decode`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`tvgw decode` is not built yet")
}
