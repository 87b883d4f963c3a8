//! `tvgw dbc`.

use std::process::ExitCode;

/// Arguments of `tvgw dbc`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`tvgw dbc` is not built yet")
}
