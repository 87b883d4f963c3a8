//! `tvgw replay`.

use std::process::ExitCode;

/// Arguments of `tvgw replay`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`tvgw replay` is not built yet")
}
