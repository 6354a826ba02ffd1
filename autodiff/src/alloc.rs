//! Opt-in tuning of the system allocator for tape workloads.
//!
//! A tape allocates a few hundred-kilobyte buffers per step and frees them all when it is
//! dropped. With glibc's defaults those buffers are returned to the kernel after every step
//! and page-faulted back in on the next, which cost about 30% of the MLP bench's time on
//! this machine. [`tune_malloc_for_tapes`] raises glibc's mmap and trim thresholds so freed
//! memory stays in the process. It changes process-wide allocator settings, so it is a
//! function the *binary* calls once at startup (the library never calls it itself); it is a
//! no-op on other platforms.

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
