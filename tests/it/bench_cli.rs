//! `qsac bench gradients` end to end: the JSON keys and their meaning, every method that is
//! (tape, adjoint, parameter-shift, finite-diff), and the clear errors (bad sizes: exit
//! status 2).

use std::process::{Command, Output};

fn qsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn bench_gradients_json_has_the_documented_keys() {
    for method in ["tape", "adjoint", "parameter-shift", "finite-diff"] {
        for precision in ["f32", "f64"] {
            let out = qsac(&[
                "bench",
                "gradients",
                "--qubits",
                "3",
                "--layers",
                "2",
                "--batch",
                "2",
                "--method",
                method,
                "--precision",
                precision,
                "--repeats",
                "1",
                "--json",
            ]);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(v["method"], method);
            assert_eq!(v["qubits"], 3);
            assert_eq!(v["layers"], 2);
            assert_eq!(v["batch"], 2);
            // reuploading(3, 2): 3 n (L - 1) + 2 n = 9 + 6.
            assert_eq!(v["params"], 15);
            assert!(v["forward_ms"].as_f64().unwrap() > 0.0);
            assert!(v["gradient_ms"].as_f64().unwrap() > 0.0);
        }
    }
}

#[test]
fn bench_gradients_errors_are_clear() {
    let out = qsac(&["bench", "gradients", "--qubits", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--qubits"));
    let out = qsac(&["bench", "gradients", "--batch", "0"]);
    assert_eq!(out.status.code(), Some(2));
}
