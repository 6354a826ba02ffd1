#![no_main]
//! See `qsac_fuzz::campaign_toml` (fuzz/src/lib.rs) for what is called and checked. Arm
//! configs resolve against `<repo>/campaigns/`, so `../configs/sac.toml` is a real config.

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../campaigns/fuzz.toml"
    ));
    let _ = qsac_fuzz::campaign_toml(data, path);
});
