//! `tvgw simulate`.

use std::process::ExitCode;

/// Arguments of `tvgw simulate`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`tvgw simulate` is not built yet")
}
