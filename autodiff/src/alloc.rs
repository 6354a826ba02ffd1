//! Opt-in tuning of the system allocator for tape workloads, and zeroed buffers for large
//! states.
//!
//! A tape allocates a few hundred-kilobyte buffers per step and frees them all when it is
//! dropped. With glibc's defaults those buffers are returned to the kernel after every step
//! and page-faulted back in on the next, which cost about 30% of the MLP bench's time on
//! this machine. [`tune_malloc_for_tapes`] raises glibc's mmap and trim thresholds so freed
//! memory stays in the process. It changes process-wide allocator settings, so it is a
//! function the *binary* calls once at startup (the library never calls it itself); it is a
//! no-op on other platforms.
//!
//! A large statevector (from 32 MiB) is an mmap of its own whatever the thresholds, so each
//! call that allocates one page-faults every 4 KiB page of it back in: at 24 qubits in f32 a
//! forward call took 32768 faults, about a fifth of its time in the kernel, and two threads
//! faulting at once queue on the process's page-table lock (measured with `perf stat`,
//! 2026-12-24). [`zeroed_vec`] asks the kernel for transparent huge pages on such buffers
//! (`madvise(MADV_HUGEPAGE)`, Linux, where the kernel grants them on request), which makes
//! those faults 512 times fewer.

/// Keep freed buffers in the process (glibc: `M_MMAP_THRESHOLD` 32 MiB, `M_TRIM_THRESHOLD`
/// 512 MiB). Returns whether the settings were applied.
pub fn tune_malloc_for_tapes() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        unsafe extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        // SAFETY: mallopt only changes glibc's allocator parameters; both values are within
        // the documented ranges (mmap threshold <= 32 MiB on 64-bit).
        unsafe {
            mallopt(M_MMAP_THRESHOLD, 32 << 20) == 1 && mallopt(M_TRIM_THRESHOLD, 512 << 20) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// The size from which [`zeroed_vec`] advises huge pages: where glibc maps a buffer of its own
/// even with [`tune_malloc_for_tapes`]'s thresholds.
pub const HUGE_PAGE_MIN_BYTES: usize = 32 << 20;

/// `len` zeros, as `vec![zero; len]`, with buffers of [`HUGE_PAGE_MIN_BYTES`] and more
/// advised as transparent huge pages before they are first written (Linux; elsewhere, or
/// where the kernel declines, an ordinary buffer). The values do not depend on it.
#[inline]
pub fn zeroed_vec<T: Copy>(len: usize, zero: T) -> Vec<T> {
    let bytes = len.saturating_mul(std::mem::size_of::<T>());
    if bytes < HUGE_PAGE_MIN_BYTES {
        return vec![zero; len];
    }
    let mut v: Vec<T> = Vec::with_capacity(len);
    advise_huge_pages(v.as_mut_ptr().cast(), bytes);
    v.resize(len, zero);
    v
}

/// `madvise(MADV_HUGEPAGE)` on the 2 MiB-aligned part of `[ptr, ptr + bytes)`; a no-op where
/// the call or the platform is missing. Nothing of the buffer has been written yet.
fn advise_huge_pages(ptr: *mut u8, bytes: usize) {
    #[cfg(target_os = "linux")]
    {
        unsafe extern "C" {
            fn madvise(addr: *mut std::ffi::c_void, len: usize, advice: i32) -> i32;
        }
        const MADV_HUGEPAGE: i32 = 14;
        const HUGE: usize = 2 << 20;
        let start = (ptr as usize).next_multiple_of(HUGE);
        let end = (ptr as usize + bytes) / HUGE * HUGE;
        if end > start {
            // SAFETY: the range lies inside one live allocation of ours; MADV_HUGEPAGE only
            // changes how the kernel backs it, never its contents. A failure (a kernel
            // without THP) leaves ordinary pages, so its result is not needed.
            unsafe {
                madvise(start as *mut std::ffi::c_void, end - start, MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (ptr, bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_vec_is_zeros_below_and_above_the_huge_page_size() {
        for len in [0, 1, 1000, HUGE_PAGE_MIN_BYTES / 8 + 3] {
            let v = zeroed_vec(len, 0.0f64);
            assert_eq!(v.len(), len);
            assert!(v.iter().all(|&x| x == 0.0));
        }
    }
}
