//! The sample circuits in `examples/circuits/`: each one runs through `qsac circuit eval`,
//! gives its closed-form value where it has one, its gradient agrees across the three
//! methods, and has its line in `docs/circuits.md`. A new sample without an entry here fails.

use std::path::{Path, PathBuf};
use std::process::Command;

/// What each sample must print: the expectation of its observable (`None`: it has none) and
/// its `<Z_q>`, in closed form.
fn expected(name: &str) -> Option<(Option<f64>, Vec<f64>)> {
    let (a, b) = (0.7f64, -0.4f64);
    Some(match name {
        // (|00> + |11>)/√2: <ZZ> = <XX> = 1, each <Z> = 0.
        "bell.json" => (Some(1.0), vec![0.0, 0.0]),
        // (|0000> + |1111>)/√2: <XXXX> = 1.
        "ghz4.json" => (Some(1.0), vec![0.0; 4]),
        // ry(b) rx(a) |0>: <Z> = cos a cos b.
        "rotations.json" => (None, vec![a.cos() * b.cos()]),
        // Depolarizing p on one half of a Bell pair: X and Y flip <ZZ>, Z keeps it, so
        // <ZZ> = (1 - p) + (p/3)(-1 - 1 + 1) = 1 - 4p/3.
        "noisy_bell.json" => (Some(1.0 - 4.0 * 0.1 / 3.0), vec![0.0, 0.0]),
        // No closed form: checked by the three methods' agreement only.
        "hardware_efficient.json" => return Some((None, Vec::new())),
        _ => return None,
    })
}

fn samples() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/circuits");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    files
}

fn eval(file: &Path, method: &str) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args([
            "circuit",
            "eval",
            file.to_str().unwrap(),
            "--method",
            method,
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} --method {method}: {}",
        file.display(),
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

#[test]
fn every_sample_circuit_evaluates_to_its_closed_form_and_its_methods_agree() {
    let files = samples();
    assert!(files.len() >= 5, "samples: {files:?}");
    let docs =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/circuits.md"))
            .unwrap();
    for f in &files {
        let name = f.file_name().unwrap().to_str().unwrap();
        let Some((expectation, z)) = expected(name) else {
            panic!("examples/circuits/{name} has no expected values in this test");
        };
        assert!(
            docs.contains(&format!("examples/circuits/{name}")),
            "docs/circuits.md does not list examples/circuits/{name}"
        );
        let adjoint = eval(f, "adjoint");
        if let Some(e) = expectation {
            let got = adjoint["expectation"].as_f64().unwrap();
            assert!(
                (got - e).abs() < 1e-12,
                "{name}: expectation {got}, want {e}"
            );
        } else if !z.is_empty() {
            assert!(adjoint["expectation"].is_null(), "{name} has no observable");
        }
        let got_z = nums(&adjoint["z"]);
        if !z.is_empty() {
            assert_eq!(got_z.len(), z.len(), "{name}");
            for (g, w) in got_z.iter().zip(&z) {
                assert!((g - w).abs() < 1e-12, "{name}: z {got_z:?}, want {z:?}");
            }
        }
        let g_adj = nums(&adjoint["gradient"]);
        for method in ["parameter-shift", "finite-diff"] {
            let g = nums(&eval(f, method)["gradient"]);
            assert_eq!(g.len(), g_adj.len(), "{name} {method}");
            let tol = if method == "finite-diff" { 1e-6 } else { 1e-12 };
            for (k, (a, b)) in g_adj.iter().zip(&g).enumerate() {
                assert!(
                    (a - b).abs() < tol,
                    "{name}: d/dθ{k} adjoint {a}, {method} {b}"
                );
            }
        }
    }
    // The rotations sample's gradient in closed form: d/da, d/db of cos a cos b.
    let rot = files
        .iter()
        .find(|f| f.ends_with("rotations.json"))
        .unwrap();
    let g = nums(&eval(rot, "adjoint")["gradient"]);
    let (a, b) = (0.7f64, -0.4f64);
    assert!((g[0] + a.sin() * b.cos()).abs() < 1e-12 && (g[1] + a.cos() * b.sin()).abs() < 1e-12);
}
