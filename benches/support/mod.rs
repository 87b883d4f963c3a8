//! What the bench binaries that run the daemon share: their knobs from the environment and
//! the machine's load, printed beside every figure (a figure taken on a loaded machine says so).

/// `name` from the environment as a number, else `default`.
pub fn env_or(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The 1, 5 and 15 minute load averages, as /proc/loadavg has them ("?" where it cannot be read).
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}
