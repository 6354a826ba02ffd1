//! `qsac circuit eval` / `explain` / `qasm` end to end: output format, closed-form values,
//! agreement of the three methods, and the file errors (exit status 2, field named).

use std::path::PathBuf;
use std::process::{Command, Output};

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("qsac-circuit-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn qsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .output()
        .unwrap()
}

fn eval_json(file: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["circuit", "eval", file.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = qsac(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn nums(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

// rx(θ0) on wire 0, ry(0.5) on wire 1, rz(θ1) on wire 1: <Z0> = cos θ0, <Z1> = cos 0.5.
const CLOSED: &str = r#"{"qubits": 2, "params": [0.3, 1.1], "ops": [
  {"gate": "rx", "wires": [0], "param": 0}, {"gate": "ry", "wires": [1], "angle": 0.5},
  {"gate": "rz", "wires": [1], "param": 1}],
  "observable": [{"coeff": 2.0, "paulis": "Z", "wires": [0]}]}"#;

#[test]
fn eval_prints_closed_form_values_for_every_method() {
    let f = write("closed.json", CLOSED);
    for m in ["adjoint", "parameter-shift", "finite-diff"] {
        let v = eval_json(&f, &["--method", m]);
        assert_eq!(v["method"], m);
        let z = nums(&v["z"]);
        assert!((z[0] - 0.3f64.cos()).abs() < 1e-14 && (z[1] - 0.5f64.cos()).abs() < 1e-14);
        // E = 2 cos θ0: dE/dθ0 = -2 sin θ0, dE/dθ1 = 0.
        assert!((v["expectation"].as_f64().unwrap() - 2.0 * 0.3f64.cos()).abs() < 1e-14);
        let g = nums(&v["gradient"]);
        assert!((g[0] + 2.0 * 0.3f64.sin()).abs() < 1e-9, "{m}: {g:?}");
        assert!(g[1].abs() < 1e-9);
    }
    // Default method is adjoint; the keys come in the documented order.
    let out = qsac(&["circuit", "eval", f.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("{\"z\":"), "{text}");
    let order: Vec<usize> = ["\"z\"", "\"expectation\"", "\"gradient\"", "\"method\""]
        .iter()
        .map(|k| text.find(k).unwrap())
        .collect();
    assert!(order.windows(2).all(|w| w[0] < w[1]));
    assert!(text.contains("\"method\":\"adjoint\""));
}

#[test]
fn without_observable_expectation_is_null_and_gradient_is_of_sum_z() {
    let f = write(
        "noobs.json",
        r#"{"qubits": 2, "params": [0.3], "ops": [{"gate": "ry", "wires": [1], "param": 0}]}"#,
    );
    let v = eval_json(&f, &[]);
    assert!(v["expectation"].is_null());
    // Σ <Z> = 1 + cos θ: gradient -sin θ.
    assert!((nums(&v["gradient"])[0] + 0.3f64.sin()).abs() < 1e-12);
}

#[test]
fn the_issue_example_agrees_across_methods_and_with_shots() {
    let f = write(
        "issue.json",
        r#"{"qubits": 3, "params": [0.1, 0.2], "ops": [{"gate": "h", "wires": [0]}, {"gate": "rx",
   "wires": [1], "param": 0}, {"gate": "crz", "wires": [0, 2], "param": 1}, {"gate": "u3",
   "wires": [2], "param": [0, 1, 0]}, {"gate": "rz", "wires": [2], "angle": 0.25}],
   "observable": [{"coeff": 1.0, "paulis": "Z", "wires": [1]}, {"coeff": -0.5, "paulis": "ZX",
   "wires": [0, 2]}]}"#,
    );
    let a = eval_json(&f, &["--method", "adjoint"]);
    let p = eval_json(&f, &["--method", "parameter-shift"]);
    let d = eval_json(&f, &["--method", "finite-diff"]);
    for (x, y) in nums(&a["gradient"]).iter().zip(nums(&p["gradient"])) {
        assert!((x - y).abs() < 1e-12);
    }
    for (x, y) in nums(&a["gradient"]).iter().zip(nums(&d["gradient"])) {
        assert!((x - y).abs() < 1e-8);
    }
    let s1 = eval_json(&f, &["--shots", "4000", "--seed", "9"]);
    let s2 = eval_json(&f, &["--shots", "4000", "--seed", "9"]);
    assert_eq!(s1, s2, "same seed, same output");
    assert_eq!(s1["method"], "parameter-shift");
    // 5 sigma of a +-1 estimate over 4000 shots, 2 terms.
    assert!(
        (s1["expectation"].as_f64().unwrap() - a["expectation"].as_f64().unwrap()).abs()
            < 5.0 * 1.5 / 4000f64.sqrt()
    );
    let out = qsac(&[
        "circuit",
        "eval",
        f.to_str().unwrap(),
        "--method",
        "adjoint",
        "--shots",
        "10",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bad_files_exit_2_and_name_the_field() {
    let cases = [
        (
            r#"{"qubits": 2, "ops": [{"gate": "h", "wires": [0]}, {"gate": "hadamard", "wires": [0]}]}"#,
            "ops[1].gate: unknown gate `hadamard`",
        ),
        (
            r#"{"qubits": 2, "ops": [{"gate": "h", "wires": [3]}]}"#,
            "ops[0].wires[0]: wire 3 out of range for 2 qubits",
        ),
        (
            r#"{"qubits": 2, "ops": [{"gate": "swap", "wires": [0]}]}"#,
            "ops[0].wires: gate swap acts on 2 wire(s), got 1",
        ),
        (
            r#"{"qubits": 2, "params": [0.1], "ops": [{"gate": "ry", "wires": [0], "param": 4}]}"#,
            "ops[0].param: parameter index 4 out of range",
        ),
        (
            r#"{"qubits": 2, "params": [0.1], "ops": [{"gate": "ry", "wires": [0], "angle": 1e999}]}"#,
            "ops[0]: angle: not a finite number",
        ),
        (
            r#"{"qubits": 2, "params": [1e999], "ops": []}"#,
            "params[0]: not a finite number",
        ),
        (
            r#"{"qubits": 2, "ops": [{"gate": "h", "wires": [0]}"#,
            "invalid circuit file",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let f = write(&format!("bad{i}.json"), text);
        let out = qsac(&["circuit", "eval", f.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        assert!(err.contains(want), "expected `{want}` in `{err}`");
        assert!(!err.contains("panicked"));
    }
    let out = qsac(&["circuit", "eval", "/nonexistent/qsac.json"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn qasm_export_prints_bound_angles() {
    let f = write("qasm.json", CLOSED);
    let out = qsac(&["circuit", "qasm", f.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("OPENQASM 2.0;\ninclude \"qelib1.inc\";\nqreg q[2];\n"),
        "{text}"
    );
    assert!(
        text.contains("rx(0.3) q[0];\nry(0.5) q[1];\nrz(1.1) q[1];\n"),
        "{text}"
    );
}

#[test]
fn explain_prints_the_steps_layout_and_passes() {
    // A file at a batch of 64: fused blocks, CNOTs relabelled, batch chunks.
    let f = write("explain.json", CLOSED);
    let out = qsac(&["circuit", "explain", f.to_str().unwrap(), "--batch", "64"]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.starts_with("2 qubits, "), "{text}");
    assert!(text.contains("block q1: ry rz (shared)"), "{text}");
    assert!(text.contains("layout: batch chunks of"), "{text}");
    // The 16-qubit ansatz at batch 1: the amplitude layout's passes and their bytes.
    let out = qsac(&["circuit", "explain", "--qubits", "16", "--layers", "2"]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("layout: amplitude"), "{text}");
    assert!(text.contains("pass   0: steps 0.."), "{text}");
    assert!(text.contains("a forward call reads and writes"), "{text}");
    // Bad input: exit 2 with the option named.
    for (args, says) in [
        (
            vec!["--qubits", "40", "--layers", "2"],
            "--qubits must be 1..=26",
        ),
        (
            vec!["--qubits", "4", "--layers", "0"],
            "--layers must be at least 1",
        ),
        (
            vec!["--qubits", "4", "--layers", "2", "--batch", "0"],
            "--batch must be at least 1",
        ),
    ] {
        let out = qsac(&[&["circuit", "explain"][..], &args].concat());
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

// rx(θ) then depolarizing(p) then readout_error(p01, p10) on wire 0, ry on wire 1:
// <Z0> = (p10 - p01) + (1 - p01 - p10)(1 - 4p/3) cos θ.
const NOISY: &str = r#"{"qubits": 2, "params": [0.3, 1.1], "ops": [
  {"gate": "rx", "wires": [0], "param": 0},
  {"channel": "depolarizing", "wires": [0], "p": 0.12},
  {"gate": "ry", "wires": [1], "param": 1},
  {"channel": "readout_error", "wires": [0], "p01": 0.03, "p10": 0.08}],
  "observable": [{"coeff": 1.0, "paulis": "Z", "wires": [0]}]}"#;

#[test]
fn noisy_files_run_on_the_density_backend_for_every_method() {
    let f = write("noisy.json", NOISY);
    let (theta, p, p01, p10) = (0.3f64, 0.12, 0.03, 0.08);
    let scale = (1.0 - p01 - p10) * (1.0 - 4.0 * p / 3.0);
    for m in ["adjoint", "parameter-shift", "finite-diff"] {
        let v = eval_json(&f, &["--method", m]);
        assert_eq!(v["method"], m);
        let e = v["expectation"].as_f64().unwrap();
        assert!(
            (e - ((p10 - p01) + scale * theta.cos())).abs() < 1e-14,
            "{m}: {e}"
        );
        assert_eq!(nums(&v["z"])[0], e);
        let g = nums(&v["gradient"]);
        assert!((g[0] + scale * theta.sin()).abs() < 1e-9, "{m}: {g:?}");
        assert!(g[1].abs() < 1e-9, "{m}: {g:?}");
    }
    // --noise on a noiseless file: depolarizing after the one-qubit gates, readout on both.
    let clean = write("closed-for-noise.json", CLOSED);
    let v = eval_json(&clean, &["--noise", "depolarizing=0.1,readout=0.02"]);
    let z0 = nums(&v["z"])[0];
    // rx then depolarizing(0.1) on wire 0, readout 0.02 both ways.
    let want = 0.96 * (1.0 - 0.4 / 3.0) * 0.3f64.cos();
    assert!((z0 - want).abs() < 1e-14, "{z0} vs {want}");
}

#[test]
fn noisy_files_name_their_errors_and_exit_2() {
    let f = write("noisy-shots.json", NOISY);
    let path = f.to_str().unwrap();
    let out = qsac(&["circuit", "qasm", path]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("ops[1] is a depolarizing channel"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = qsac(&["circuit", "eval", path, "--noise", "depolarizing=1.5"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("depolarizing = 1.5 is not a probability")
    );
    let bad = write(
        "noisy-bad.json",
        &NOISY.replace(r#""p01": 0.03"#, r#""p01": 1.03"#),
    );
    let out = qsac(&["circuit", "eval", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("ops[3].p01: 1.03 is not a probability in [0, 1]"),
        "{err}"
    );
}

/// Exit status 2 and a message containing `want`.
fn fails_with(args: &[&str], want: &str) {
    let out = qsac(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(want), "{args:?}: {err}");
}

#[test]
fn sampled_noisy_runs_are_seeded_and_within_their_standard_errors() {
    // --shots (from the exact density matrix) and --trajectories on a noisy file: values
    // within 5 standard errors of the closed form, the gradient within 5 of its rough
    // standard error (each of the two shifted terms a ±1 mean over S samples: se <= 1/√S),
    // the same seed gives the same output, another seed another.
    let f = write("noisy-sampled.json", NOISY);
    let (theta, p, p01, p10) = (0.3f64, 0.12, 0.03, 0.08);
    let scale = (1.0 - p01 - p10) * (1.0 - 4.0 * p / 3.0);
    let exact = (p10 - p01) + scale * theta.cos();
    let exact_g = -scale * theta.sin();
    for flag in ["--shots", "--trajectories"] {
        let n = 20_000;
        let args = [flag, "20000", "--seed", "5"];
        let v = eval_json(&f, &args);
        assert_eq!(v["method"], "parameter-shift");
        let e = v["expectation"].as_f64().unwrap();
        let se = v["expectation_stderr"].as_f64().unwrap();
        assert!(se > 0.0 && se < 0.01, "{flag}: stderr {se}");
        assert!(
            (e - exact).abs() < 5.0 * se,
            "{flag}: {e} vs {exact} ({se})"
        );
        assert_eq!(nums(&v["z_stderr"]).len(), 2);
        let g = nums(&v["gradient"]);
        let g_se = (2.0f64 / n as f64).sqrt() * 0.5;
        assert!(
            (g[0] - exact_g).abs() < 5.0 * g_se,
            "{flag}: {g:?} vs {exact_g}"
        );
        assert_eq!(eval_json(&f, &args), v, "{flag}: same seed, same output");
        assert_ne!(eval_json(&f, &[flag, "20000", "--seed", "6"]), v, "{flag}");
    }
    // --noise with sampling on a noiseless file works the same way.
    let clean = write("closed-for-sampled-noise.json", CLOSED);
    let v = eval_json(
        &clean,
        &["--noise", "depolarizing=0.1", "--trajectories", "100"],
    );
    assert_eq!(nums(&v["z"]).len(), 2);
    // The exact paths print no standard errors.
    assert!(eval_json(&f, &[]).get("z_stderr").is_none());
}

#[test]
fn sampling_flags_name_their_errors_and_exit_2() {
    let f = write("noisy-sampled-errors.json", NOISY);
    let clean = write("closed-sampled-errors.json", CLOSED);
    let (f, clean) = (f.to_str().unwrap(), clean.to_str().unwrap());
    fn eval<'a>(file: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
        let mut a = vec!["circuit", "eval", file];
        a.extend_from_slice(extra);
        a
    }
    fails_with(&eval(f, &["--shots", "0"]), "--shots must be at least 1");
    fails_with(
        &eval(f, &["--trajectories", "0"]),
        "--trajectories must be at least 1",
    );
    fails_with(
        &eval(f, &["--shots", "10", "--trajectories", "10"]),
        "give one",
    );
    fails_with(
        &eval(f, &["--trajectories", "10", "--method", "adjoint"]),
        "--trajectories works with --method parameter-shift only",
    );
    fails_with(
        &eval(f, &["--shots", "10", "--method", "finite-diff"]),
        "--shots works with --method parameter-shift only",
    );
    fails_with(
        &eval(clean, &["--trajectories", "10"]),
        "--trajectories needs noise",
    );
    fails_with(&eval(f, &["--seed", "3"]), "--seed seeds a sampler");
}
