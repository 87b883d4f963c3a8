//! `tvgw sim_ecu`.

use std::process::ExitCode;

/// Arguments of `tvgw sim_ecu`.
#[derive(clap::Args, Debug)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`tvgw sim_ecu` is not built yet")
}
