//! `qsac bench gradients` and `qsac bench update` end to end: the JSON keys and their meaning,
//! every method that is (tape, adjoint, parameter-shift, finite-diff), the memory mode, and the
//! clear errors (bad sizes: exit status 2).

use std::process::{Command, Output};

fn qsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .output()
        .unwrap()
}

/// Run `qsac args` (expected to succeed, stderr shown if not) and parse its JSON line.
fn qsac_json(args: &[&str]) -> serde_json::Value {
    let out = qsac(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn bench_gradients_json_has_the_documented_keys() {
    for method in ["tape", "adjoint", "parameter-shift", "finite-diff"] {
        for precision in ["f32", "f64"] {
            let v = qsac_json(&[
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

#[test]
fn bench_gradients_memory_and_distinct_inputs() {
    let v = qsac_json(&[
        "bench",
        "gradients",
        "--qubits",
        "3",
        "--layers",
        "4",
        "--batch",
        "8",
        "--method",
        "tape",
        "--distinct-inputs",
        "--memory",
        "--json",
    ]);
    // One input column per qubit and upload round.
    assert_eq!(v["inputs"], 3 * 4);
    assert!(v["peak_extra_kib"].as_u64().is_some(), "{v}");
    // The binary counts heap bytes exactly: at least the 3-qubit states of the batch.
    let heap = v["peak_heap_kib"].as_f64().expect("peak_heap_kib");
    assert!(heap * 1024.0 >= (8 * 8 * 2 * 4) as f64, "{v}");
}

#[test]
fn bench_update_times_a_config_and_rejects_bad_sizes() {
    let config = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/sac.toml");
    let config = config.to_str().unwrap();
    let v = qsac_json(&[
        "bench",
        "update",
        "--config",
        config,
        "--batch",
        "8",
        "--repeats",
        "1",
        "--threads",
        "1",
        "--json",
    ]);
    assert_eq!(v["config"], "sac");
    assert_eq!(v["batch"], 8);
    assert_eq!(v["threads"], 1);
    assert!(v["update_ms"].as_f64().unwrap() > 0.0);
    let out = qsac(&["bench", "update", "--config", config, "--batch", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--batch"));
    let out = qsac(&["bench", "update", "--config", "no/such.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such.toml"));
}

#[test]
fn large_state_gradients_hold_at_most_three_state_vectors() {
    // 20 qubits in f32 take the large-state path (tiled passes, no per-wire pair tables):
    // the gradient call, compile included, holds ψ and λ plus per-thread scratch tiles of
    // a few hundred KiB, counted exactly by the binary's allocator. (Before the tiled path
    // the same call held 20 pair tables of 8 MiB each besides.)
    let state_kib = ((1usize << 20) * 2 * 4 / 1024) as f64;
    for method in ["adjoint", "tape"] {
        let v = qsac_json(&[
            "bench",
            "gradients",
            "--qubits",
            "20",
            "--layers",
            "1",
            "--batch",
            "1",
            "--method",
            method,
            "--precision",
            "f32",
            "--threads",
            "--memory",
            "--json",
        ]);
        let heap = v["peak_heap_kib"].as_f64().expect("peak_heap_kib");
        assert!(heap >= 2.0 * state_kib, "{method}: {v}");
        assert!(
            heap <= 2.5 * state_kib,
            "{method}: {heap} KiB held, states of {state_kib} KiB"
        );
    }
}

/// A 3-qubit, 3-parameter, input-free circuit file in a fresh temp directory.
fn tiny_circuit_file(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("qsac-bench-circuit-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("tiny.json");
    std::fs::write(
        &p,
        r#"{"qubits": 3, "params": [0.1, 0.2, 0.3],
            "ops": [{"gate": "h", "wires": [0]},
                    {"gate": "rx", "wires": [1], "param": 0},
                    {"gate": "cx", "wires": [0, 1]},
                    {"gate": "ry", "wires": [2], "param": 1},
                    {"gate": "rz", "wires": [0], "param": 2}]}"#,
    )
    .unwrap();
    p
}

#[test]
fn bench_gradients_times_a_circuit_file() {
    let file = tiny_circuit_file("ok");
    for method in ["adjoint", "parameter-shift"] {
        let v = qsac_json(&[
            "bench",
            "gradients",
            "--circuit",
            file.to_str().unwrap(),
            "--batch",
            "1",
            "--method",
            method,
            "--precision",
            "f64",
            "--repeats",
            "1",
            "--json",
        ]);
        assert_eq!(v["method"], method);
        assert_eq!(v["circuit"], file.to_str().unwrap());
        // Sizes come from the file, not from the --qubits/--layers defaults (8 x 20).
        assert_eq!(v["qubits"], 3);
        assert_eq!(v["params"], 3);
        assert_eq!(v["inputs"], 0);
        assert_eq!(v["batch"], 1);
        assert!(v.get("layers").is_none(), "a file has no layers: {v}");
        for what in ["forward", "gradient"] {
            let ms = |k: &str| v[format!("{what}{k}_ms")].as_f64().unwrap();
            assert!(ms("") > 0.0);
            assert!(ms("_min") <= ms("") && ms("") <= ms("_max"), "{v}");
        }
    }
    // The ansatz run names its source too, and keeps its layers.
    let v = qsac_json(&[
        "bench",
        "gradients",
        "--qubits",
        "2",
        "--layers",
        "2",
        "--repeats",
        "1",
        "--json",
    ]);
    assert_eq!(v["circuit"], "reuploading(2, 2)");
    assert_eq!(v["layers"], 2);
}

#[test]
fn bench_gradients_circuit_rejects_size_flags() {
    let file = tiny_circuit_file("conflict");
    let f = file.to_str().unwrap();
    for extra in [
        &["--qubits", "3"][..],
        &["--layers", "2"][..],
        &["--distinct-inputs"][..],
    ] {
        let mut args = vec!["bench", "gradients", "--circuit", f, "--json"];
        args.extend_from_slice(extra);
        let out = qsac(&args);
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--circuit") && err.contains(extra[0]), "{err}");
        // Refused before any timing: nothing on stdout.
        assert!(out.stdout.is_empty());
    }
    let out = qsac(&["bench", "gradients", "--circuit", "/nonexistent/qsac.json"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/qsac.json"));
}
