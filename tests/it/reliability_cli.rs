//! Reliability of the command line around files and settings (issue 34, round two): inputs
//! that are not regular files or are too large, results kept when a figure cannot be written,
//! temporary files cleaned up, a resumed run keeping its reference and refusing another
//! config's checkpoint, messages that say what is wrong, settings refused with a reason, and
//! read-only commands that write nothing next to their input by default.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn qsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .output()
        .unwrap()
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qsac-rel-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(rel)
        .to_str()
        .unwrap()
        .to_string()
}

/// Exit status 2 and a message containing every one of `want`; returns the message.
fn fails_with(args: &[&str], want: &[&str]) -> String {
    let out = qsac(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: {w:?} not in {err}");
    }
    err
}

#[test]
fn a_device_or_an_oversized_file_given_as_input_is_refused_at_once() {
    let d = dir("devzero");
    let run = d.join("run");
    std::fs::create_dir_all(&run).unwrap();
    std::os::unix::fs::symlink("/dev/zero", run.join("checkpoint.qsac")).unwrap();
    let run = run.to_str().unwrap();
    let out = d.join("x");
    let out = out.to_str().unwrap();
    let cases: [&[&str]; 6] = [
        &["campaign", "status", "/dev/zero"],
        &["train", "--config", "/dev/zero"],
        &["circuit", "eval", "/dev/zero"],
        &["eval", "--checkpoint", "/dev/zero", "--histogram", out],
        &["train", "--resume", run],
        &["plot", "curve", "/dev/zero", "--out", out],
    ];
    for args in cases {
        let t0 = Instant::now();
        let named = if args[1] == "--resume" {
            "checkpoint.qsac"
        } else {
            "/dev/zero"
        };
        fails_with(args, &[named, "is a character device, not a regular file"]);
        // It grew to gigabytes within seconds before.
        assert!(t0.elapsed() < Duration::from_secs(20), "{args:?}");
    }
    fails_with(
        &["train", "--config", d.to_str().unwrap()],
        &["is a directory, not a regular file"],
    );
    // A sparse 65 MiB config: over the 64 MiB text cap, refused before it is read.
    let big = d.join("big.toml");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(65 << 20)
        .unwrap();
    fails_with(
        &["train", "--config", big.to_str().unwrap()],
        &["big.toml", "68157440 bytes", "limit of 67108864 bytes (64.0 MiB)"],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_byte_order_mark_at_the_start_of_a_config_is_accepted() {
    let d = dir("bom");
    let text = std::fs::read_to_string(repo("configs/sac.toml")).unwrap();
    let cfg = d.join("sac.toml");
    std::fs::write(&cfg, format!("\u{feff}{text}")).unwrap();
    let out = qsac(&["models", "--config", cfg.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("Total params: 4801"));
    std::fs::remove_dir_all(&d).unwrap();
}
