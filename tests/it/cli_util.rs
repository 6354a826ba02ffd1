//! What the command-line tests share: running the `qsac` binary, a fresh scratch directory,
//! and the "exit 2 naming what is wrong" check.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the `qsac` binary with `args` in the current directory.
pub(crate) fn qsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .output()
        .unwrap()
}

/// An empty directory `qsac-<prefix>-<tag>-<pid>` under the temporary directory.
pub(crate) fn fresh_dir(prefix: &str, tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("qsac-{prefix}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Exit status 2 and a message containing every one of `want`; returns the message.
pub(crate) fn fails_with(args: &[&str], want: &[&str]) -> String {
    let out = qsac(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: {w:?} not in {err}");
    }
    err
}
