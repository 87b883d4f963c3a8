//! Shared by the vcan integration tests (tests/vcan_*.rs): which interface to use, and the
//! rule that decides what a test does where SocketCAN is missing.
//!
//! The tests need a real CAN interface. `tools/test-all` runs them in a VM (or a network
//! namespace) that has vcan and sets `TVGW_VCAN` to the interface to use and
//! `TVGW_VCAN_IFACES` to all of them. Without `TVGW_VCAN` a test prints that it did not run
//! and passes, but only outside CI or when `TVGW_VCAN_DEFERRED` says that the vcan step of
//! `tools/test-all` runs it afterwards; under `CI` otherwise it fails, so that no vcan test
//! is ever skipped without notice.

#![allow(dead_code)]

/// The interface a vcan test uses, or `None` (after saying so) when it cannot run here.
pub fn iface(test: &str) -> Option<String> {
    match std::env::var("TVGW_VCAN") {
        Ok(v) if !v.trim().is_empty() => Some(v.trim().to_string()),
        _ => {
            let deferred = std::env::var_os("TVGW_VCAN_DEFERRED").is_some();
            if std::env::var_os("CI").is_some() && !deferred {
                panic!(
                    "{test}: TVGW_VCAN is not set under CI: the vcan tests must run through \
                     tools/test-all (tools/vcan-vm), not be skipped"
                );
            }
            eprintln!(
                "{test}: NOT RUN: no CAN interface (TVGW_VCAN unset){}",
                if deferred {
                    "; the vcan step of tools/test-all runs it"
                } else {
                    "; run tools/test-all or tools/vcan-vm"
                }
            );
            None
        }
    }
}

/// Every interface the harness made (at least the one from [`iface`]).
pub fn ifaces(test: &str) -> Option<Vec<String>> {
    let first = iface(test)?;
    let all: Vec<String> = std::env::var("TVGW_VCAN_IFACES")
        .unwrap_or_default()
        .split_whitespace()
        .map(str::to_string)
        .collect();
    Some(if all.is_empty() { vec![first] } else { all })
}

/// Skip the rest of a test (returning from it) when it cannot run here.
#[macro_export]
macro_rules! vcan_iface {
    ($name:expr) => {
        match vcan_support::iface($name) {
            Some(i) => i,
            None => return,
        }
    };
}
