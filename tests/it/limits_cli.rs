//! Sizes that come from input are bounded before anything is allocated: `--shots` of
//! `circuit eval`, `eval` and `robustness`, and `--trajectories`; a statevector against the machine's available
//! memory; `units` and VQC `layers` of a config, in `train` and `campaign status`. Each is
//! exit status 2 with a message naming the size and the limit (never a panic or an abort).

use std::path::{Path, PathBuf};

use crate::cli_util::{fails_with, fresh_dir, qsac};

fn dir(tag: &str) -> PathBuf {
    fresh_dir("limits", tag)
}

const CLOSED: &str = r#"{"qubits": 2, "params": [0.3], "ops": [
  {"gate": "rx", "wires": [0], "param": 0}]}"#;

#[test]
fn shots_beyond_the_limit_are_refused_in_every_command() {
    let d = dir("shots");
    let f = d.join("c.json");
    std::fs::write(&f, CLOSED).unwrap();
    let f = f.to_str().unwrap();
    for shots in ["18446744073709551615", "1000000000000"] {
        let want = [format!("--shots {shots}"), "limit 134217728".into()];
        let want: Vec<&str> = want.iter().map(String::as_str).collect();
        fails_with(&["circuit", "eval", f, "--shots", shots], &want);
        // Refused before the checkpoint is even read.
        fails_with(
            &[
                "eval",
                "--checkpoint",
                "/nonexistent/c.qsac",
                "--shots",
                shots,
            ],
            &want,
        );
        let out = d.join("sweep");
        fails_with(
            &[
                "robustness",
                "--policy",
                "a=/nonexistent/policy.qsacp",
                "--noise",
                "depolarizing",
                "--strengths",
                "0.1",
                "--shots",
                &format!("0,{shots}"),
                "--out",
                out.to_str().unwrap(),
            ],
            &want,
        );
    }
    // --trajectories likewise (it panicked with "capacity overflow").
    let huge = "18446744073709551615";
    let want = ["--trajectories 18446744073709551615", "limit 16777216"];
    let noisy = ["--noise", "depolarizing=0.1", "--trajectories", huge];
    fails_with(&[&["circuit", "eval", f][..], &noisy].concat(), &want);
    fails_with(
        &[&["eval", "--checkpoint", "/nonexistent/c.qsac"][..], &noisy].concat(),
        &want,
    );
    // At the limit, it runs.
    let out = qsac(&["circuit", "eval", f, "--shots", "1000"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&d).unwrap();
}

fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    Some(line.split_whitespace().nth(1)?.parse::<u64>().ok()? * 1024)
}

#[test]
fn a_statevector_larger_than_the_available_memory_is_refused() {
    // 30 qubits pass the statevector's "at most 30"; a copy is 16 GiB, the evaluation holds
    // about three.
    if mem_available().is_none_or(|m| m >= 48 << 30) {
        eprintln!("skipped: this machine could hold three 30-qubit statevectors");
        return;
    }
    let d = dir("memory");
    let f = d.join("big.json");
    std::fs::write(
        &f,
        r#"{"qubits": 30, "params": [0.3], "ops": [{"gate": "rx", "wires": [0], "param": 0}]}"#,
    )
    .unwrap();
    fails_with(
        &["circuit", "eval", f.to_str().unwrap()],
        &[
            "big.json",
            "30-qubit statevector is 16.0 GiB",
            "MemAvailable",
        ],
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// configs/NAME.toml with `from` replaced by `to`, written into `d`.
fn edited_config(d: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("configs/{name}.toml")),
    )
    .unwrap();
    assert!(text.contains(from), "{from}");
    let p = d.join(format!("{name}.toml"));
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    p
}

#[test]
fn huge_units_or_vqc_layers_in_a_config_are_refused_by_train_and_campaign_status() {
    let d = dir("config");
    let cases = [
        (
            "sac",
            "{ dense = { units = 64, activation = \"relu\" } }",
            "{ dense = { units = 100000000, activation = \"relu\" } }",
            "critic: layer 0 (dense): units = 100000000 is more than the limit 1048576",
        ),
        (
            "qsac_actor",
            "{ vqc = { qubits = 6, layers = 4 } }",
            "{ vqc = { qubits = 6, layers = 100000000 } }",
            "actor: layer 0 (vqc): layers = 100000000 is more than the limit 10000",
        ),
    ];
    for (name, from, to, want) in cases {
        let cfg = edited_config(&d, name, from, to);
        let out = d.join("run");
        fails_with(
            &[
                "train",
                "--quiet",
                "--config",
                cfg.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &[cfg.to_str().unwrap(), want],
        );
        assert!(!out.exists());
        let campaign = d.join("c.toml");
        std::fs::write(
            &campaign,
            format!(
                "name = \"t\"\nepisodes = 3\nseeds = [0]\n[[arms]]\nname = \"a\"\nconfig = \"{}\"\n",
                cfg.display()
            ),
        )
        .unwrap();
        fails_with(&["campaign", "status", campaign.to_str().unwrap()], &[want]);
    }
    std::fs::remove_dir_all(&d).unwrap();
}
