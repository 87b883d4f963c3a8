//! systemd `Type=notify` support: readiness, status text, watchdog pings, stopping.
//!
//! Outside systemd (no `NOTIFY_SOCKET`) every call does nothing. With `WatchdogSec=` set,
//! systemd passes `WATCHDOG_USEC`; the daemon pings at half that interval (sd_watchdog_enabled(3)
//! recommends pinging well within it), and only while the cycle thread makes progress, so
//! a stuck cycle loop gets the service restarted.

use std::time::Duration;

use sd_notify::NotifyState;

/// The link to the service manager.
#[derive(Debug, Clone)]
pub struct Systemd {
    watchdog: Option<Duration>,
}

impl Systemd {
    /// Read `WATCHDOG_USEC`/`WATCHDOG_PID` from the environment.
    pub fn from_env() -> Systemd {
        let mut usec = 0u64;
        let watchdog = if sd_notify::watchdog_enabled(false, &mut usec) && usec > 0 {
            Some(Duration::from_micros(usec))
        } else {
            None
        };
        Systemd { watchdog }
    }

    /// The watchdog interval systemd asked for, if any.
    pub fn watchdog(&self) -> Option<Duration> {
        self.watchdog
    }

    /// How often to ping: half the watchdog interval.
    pub fn ping_interval(&self) -> Option<Duration> {
        self.watchdog.map(|w| w / 2)
    }

    fn send(&self, states: &[NotifyState]) {
        if let Err(e) = sd_notify::notify(false, states) {
            tracing::warn!("systemd notification failed: {e}");
        }
    }

    /// Start-up is complete: the first cycle has run.
    pub fn ready(&self, status: &str) {
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
    }

    /// A status line for `systemctl status`.
    pub fn status(&self, status: &str) {
        self.send(&[NotifyState::Status(status)]);
    }

    /// The cycle loop is alive.
    pub fn ping(&self) {
        if self.watchdog.is_some() {
            self.send(&[NotifyState::Watchdog]);
        }
    }

    /// A controlled stop has begun.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }
}
