#![no_main]
//! See `qsac_fuzz::checkpoint` (fuzz/src/lib.rs) for what is called and checked.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = qsac_fuzz::checkpoint(data);
});
