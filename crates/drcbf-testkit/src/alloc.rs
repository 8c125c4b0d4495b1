//! A counting global allocator for the allocation tests (`tests/no_alloc_*.rs`), each
//! of which installs it itself:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: drcbf_testkit::alloc::Counting = drcbf_testkit::alloc::Counting;
//! ```
//!
//! While [`count`] runs, every heap allocation and
//! reallocation made by the thread that called it adds one. Only that thread: counted
//! over all threads, `no_alloc_filter` saw 4 allocations from another thread (the test
//! harness's, which runs beside the test) in 2 of 40 runs of one series and 32 of 60 of
//! another, on a shared 2-core machine. The code under test spawns no threads;
//! MuJoCo's own buffers come from its C allocator and are never counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The counting allocator: the system's, counting what [`count`]'s thread asks of it.
pub struct Counting;

thread_local! {
    // `const` and without a destructor: reading it never allocates.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

/// Whether this thread is counting (false while its thread-locals are torn down).
fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

// SAFETY: every call is forwarded to the system allocator unchanged; counting touches
// only an atomic and a thread-local flag, never the heap.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations counted so far by the [`count`] under way (or the last one's total).
pub fn allocations() -> usize {
    ALLOCS.load(Ordering::SeqCst)
}

/// Runs `f`, counting the allocations this thread makes meanwhile; returns its result
/// and the count.
pub fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    ALLOCS.store(0, Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, allocations())
}
