//! `tvgw run`.

use std::process::ExitCode;

/// Arguments of `tvgw run`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`tvgw run` is not built yet")
}
