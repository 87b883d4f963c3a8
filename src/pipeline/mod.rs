//! The gateway's per-cycle core: frames in, frames out, time passed in. No I/O.
