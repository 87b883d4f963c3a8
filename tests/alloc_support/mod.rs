//! A counting global allocator for the allocation tests (tests/*_alloc.rs): the system
//! allocator, with every `alloc` and `realloc` counted. Each test crate installs its own
//! `#[global_allocator] static` of [`Counting`] and chooses what it counts: every thread's
//! allocations, or only those of threads that asked to be counted (the test harness's own
//! threads allocate when they like).
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, counting allocations into [`allocations`].
pub struct Counting {
    /// Count only on threads that called [`count_this_thread`] (else on every thread).
    marked_threads_only: bool,
}

impl Counting {
    /// Counts the allocations of every thread.
    pub const fn all_threads() -> Counting {
        Counting {
            marked_threads_only: false,
        }
    }

    /// Counts only the allocations of threads marked with [`count_this_thread`].
    pub const fn marked_threads() -> Counting {
        Counting {
            marked_threads_only: true,
        }
    }

    fn count(&self) {
        if !self.marked_threads_only || COUNTED.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
    }
}

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (const-initialised: no allocation).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.count();
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        self.count();
        System.realloc(ptr, layout, new_size)
    }
}

/// Allocations counted so far.
pub fn allocations() -> usize {
    ALLOCATIONS.load(Ordering::SeqCst)
}

/// Mark (or unmark) the calling thread for a [`Counting::marked_threads`] allocator.
pub fn count_this_thread(on: bool) {
    COUNTED.with(|c| c.set(on));
}

/// Runs `f` on this thread, marked for counting; its result and the allocations it made.
pub fn counted<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = allocations();
    count_this_thread(true);
    let r = f();
    count_this_thread(false);
    (r, allocations() - before)
}
