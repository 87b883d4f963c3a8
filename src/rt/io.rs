//! The I/O runtime: one tokio current-thread runtime on a thread of its own (`tvgw-io`),
//! started the first time anything asks for it and running for the rest of the process.
//!
//! Everything that waits on the outside world runs there as a task: the receive task of every
//! bus ([`RxLoop`](super::RxLoop), socketcan's tokio sockets), and in the daemon the signals,
//! the systemd notifications and watchdog pings, and the statistics lines. The threads that
//! keep time (the daemon's cycle thread, the simulated vehicle's step thread) run no async
//! code: frames reach them through a bounded queue they block on, and they send with one
//! non-blocking system call each.
//!
//! One runtime for the process rather than one per caller: a socket is registered with the
//! reactor of the runtime it was opened in, so opening ([`CanBus`](super::socket::CanBus)) and
//! receiving must use the same one, and one thread is all the I/O of a gateway needs.

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use tokio::runtime::{Builder, Handle};
use tokio::task::JoinHandle;

/// The name of the runtime's thread.
pub const THREAD_NAME: &str = "tvgw-io";

static HANDLE: Mutex<Option<Handle>> = Mutex::new(None);

/// The handle of the process's I/O runtime, starting it on first use. Fails only when the
/// operating system refuses the thread or the runtime's event loop (`epoll`, `eventfd`).
pub fn handle() -> std::io::Result<Handle> {
    let mut held = HANDLE
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some(h) = held.as_ref() {
        return Ok(h.clone());
    }
    let runtime = Builder::new_current_thread().enable_all().build()?;
    let handle = runtime.handle().clone();
    std::thread::Builder::new()
        .name(THREAD_NAME.into())
        .spawn(move || runtime.block_on(std::future::pending::<()>()))?;
    *held = Some(handle.clone());
    Ok(handle)
}

/// Run `task` on the I/O runtime.
pub fn spawn<F>(task: F) -> std::io::Result<JoinHandle<F::Output>>
where
    F: Future + Send + 'static,
    F::Output: Send + 'static,
{
    Ok(handle()?.spawn(task))
}

/// Wait for `task` to end, on a thread outside the runtime (`Handle::block_on` panics on the
/// runtime's own thread); `Err` when it panicked, `None` when it was aborted.
pub fn join<T>(task: JoinHandle<T>) -> Result<Option<T>, std::io::Error> {
    let h = handle()?;
    match h.block_on(task) {
        Ok(v) => Ok(Some(v)),
        Err(e) if e.is_cancelled() => Ok(None),
        Err(_) => Err(std::io::Error::other("an I/O task panicked")),
    }
}

/// A flag set on SIGINT or SIGTERM, by a task on the I/O runtime (the handlers are in place
/// when this returns). With `exit_on_second`, a second signal while the first is being
/// handled ends the process at once (status 1), for a stop that hangs.
pub fn stop_on_signals(exit_on_second: bool) -> std::io::Result<Arc<AtomicBool>> {
    use tokio::signal::unix::{signal, SignalKind};
    let rt = handle()?;
    let (mut int, mut term) = {
        let _in_runtime = rt.enter();
        (
            signal(SignalKind::interrupt())?,
            signal(SignalKind::terminate())?,
        )
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    rt.spawn(async move {
        loop {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
            if flag.swap(true, Ordering::SeqCst) && exit_on_second {
                std::process::exit(1);
            }
        }
    });
    Ok(stop)
}

/// Put the I/O runtime's thread at SCHED_FIFO `priority`: the change is made by a task on
/// that thread (a thread can only be named to the scheduler from inside, `sched::set_fifo`).
/// For the data-triggered cycle, whose wake-up comes through the receive tasks.
pub fn set_fifo(priority: u8) -> std::io::Result<()> {
    let task = spawn(async move { super::sched::set_fifo(priority) })?;
    join(task)?.unwrap_or_else(|| Err(std::io::Error::other("the I/O task was cancelled")))
}
