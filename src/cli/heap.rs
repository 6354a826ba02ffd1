//! The peak of live heap bytes over a region of code, for `qsac bench gradients --memory`.
//!
//! `VmHWM` alone could not tell 2 circuit layers from 20: the kernel batches its resident-set
//! counters per thread, and the same call read anywhere from 1.3 to 1.9 MiB across processes.
//! [`CountingAlloc`] wraps the system allocator and, only while a [`measure`] region runs,
//! adds up the bytes allocated and freed, so the peak it reports is exact and the same on
//! every run. Outside a region it costs one relaxed load per allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicIsize, AtomicUsize, Ordering::Relaxed};

/// The system allocator with opt-in byte counting (registered by the `qsac` binary).
pub struct CountingAlloc;

static COUNTING: AtomicBool = AtomicBool::new(false);
/// Bytes allocated minus bytes freed since the region started (frees of older blocks make it
/// negative).
static NET: AtomicIsize = AtomicIsize::new(0);
static PEAK: AtomicIsize = AtomicIsize::new(0);
static EVENTS: AtomicUsize = AtomicUsize::new(0);

fn count(delta: isize) {
    let now = NET.fetch_add(delta, Relaxed) + delta;
    PEAK.fetch_max(now, Relaxed);
    EVENTS.fetch_add(1, Relaxed);
}

// SAFETY: every call forwards to `System` with the caller's layout unchanged; the counters
// are atomics that never allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if COUNTING.load(Relaxed) && !p.is_null() {
            count(layout.size() as isize);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        if COUNTING.load(Relaxed) && !p.is_null() {
            count(layout.size() as isize);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        if COUNTING.load(Relaxed) {
            count(-(layout.size() as isize));
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if COUNTING.load(Relaxed) && !p.is_null() {
            count(new_size as isize - layout.size() as isize);
        }
        p
    }
}

/// Run `f` and return its result with the most heap bytes it held at once beyond what was
/// live when it started, or `None` when [`CountingAlloc`] is not the global allocator (the
/// library used from another binary). Regions must not overlap.
pub fn measure<R>(f: impl FnOnce() -> R) -> (R, Option<usize>) {
    NET.store(0, Relaxed);
    PEAK.store(0, Relaxed);
    EVENTS.store(0, Relaxed);
    COUNTING.store(true, Relaxed);
    let r = f();
    COUNTING.store(false, Relaxed);
    let seen = EVENTS.load(Relaxed) > 0;
    (r, seen.then(|| PEAK.load(Relaxed).max(0) as usize))
}
