//! Shared by the command-line tests (tests/*_cli.rs): the tvgw binary under test, run to its
//! end with the arguments a user would type.
#![allow(dead_code)]

use std::process::Command;

/// Run `tvgw ARGS...`: whether it succeeded, its stdout and its stderr.
pub fn tvgw(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args(args)
        .output()
        .expect("run tvgw");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
