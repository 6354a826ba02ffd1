//! The fuzz corpora (`fuzz/corpus/<target>/`, minimised by `cargo fuzz cmin`) replayed as
//! ordinary tests, without libFuzzer: every file goes through the same calls as its fuzz
//! target (the shared `fuzz/src/lib.rs`, included below), which must return, Ok or Err, and
//! never panic. Each reader also gets a few known-bad inputs that must be errors whose message
//! says what is wrong. How the corpora were made: `fuzz/README.md`.

use std::path::{Path, PathBuf};

#[path = "../../fuzz/src/lib.rs"]
mod checks;

use checks::Outcome;

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p = e.unwrap().path();
            let bytes = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (p, bytes)
        })
        .collect();
    files.sort();
    assert!(
        !files.is_empty(),
        "{}: empty corpus (a replay that reads nothing asserts nothing)",
        dir.display()
    );
    files
}

/// Runs `check` on every corpus file of `target` (a panic names the file) and asserts that
/// the corpus holds both accepted and rejected inputs.
fn replay(target: &str, check: impl Fn(&[u8]) -> Outcome) {
    let (mut accepted, mut rejected) = (0, 0);
    for (path, bytes) in corpus(target) {
        let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| check(&bytes)))
            .unwrap_or_else(|_| panic!("{target}: {} panicked", path.display()));
        match out {
            Outcome::Accepted => accepted += 1,
            Outcome::Rejected(m) => {
                assert!(!m.is_empty(), "{}: empty error message", path.display());
                rejected += 1;
            }
            Outcome::NotText => {}
        }
    }
    assert!(
        accepted > 0 && rejected > 0,
        "{target}: {accepted} accepted, {rejected} rejected"
    );
}

fn rejected(out: Outcome) -> String {
    match out {
        Outcome::Rejected(m) => m,
        other => panic!("expected an error, got {other:?}"),
    }
}

fn assert_names(out: Outcome, words: &[&str]) {
    let m = rejected(out);
    for w in words {
        assert!(m.contains(w), "{w:?} not in: {m}");
    }
}

#[test]
fn circuit_json_corpus() {
    replay("circuit_json", checks::circuit_json);
}

#[test]
fn circuit_json_rejects_huge_registers_without_allocating() {
    use checks::circuit_json as c;
    // A float where a count belongs, a count beyond the simulator's limit, and beyond u64.
    assert_names(
        c(br#"{"qubits": 1e9, "ops": []}"#),
        &["invalid circuit file", "floating point", "expected usize"],
    );
    assert_names(
        c(br#"{"qubits": 1000000000, "ops": []}"#),
        &["qubits:", "1000000000"],
    );
    assert_names(c(br#"{"qubits": 31, "ops": []}"#), &["qubits:", "31"]);
    assert_names(
        c(br#"{"qubits": 18446744073709551616, "ops": []}"#),
        &["invalid circuit file"],
    );
    assert_names(c(br#"{"qubits": 0, "ops": []}"#), &["qubits:"]);
    assert_names(
        c(br#"{"qubits": 2, "ops": [{"gate": "h", "wires": [18446744073709551615]}]}"#),
        &["ops[0].wires[0]", "out of range for 2 qubits"],
    );
    assert_names(
        c(br#"{"qubits": 2, "ops": [{"gate": "cx", "wires": [1, 1]}]}"#),
        &["ops[0].wires", "used twice"],
    );
    assert_names(
        c(br#"{"qubits": 2, "ops": [{"gate": "h", "wires": [0]}"#),
        &["invalid circuit file", "EOF"],
    );
    // `param` takes one index or a list (an untagged enum, which buffers any JSON value): deep
    // nesting there stops at serde_json's recursion limit.
    let deep = format!(
        r#"{{"qubits": 1, "ops": [{{"gate": "rx", "wires": [0], "param": {}"#,
        "[".repeat(100_000)
    );
    assert_names(c(deep.as_bytes()), &["ops[0]", "recursion limit exceeded"]);
    assert_eq!(c(b"\xff\xfe"), Outcome::NotText);
    assert_eq!(
        c(br#"{"qubits": 30, "ops": [{"gate": "h", "wires": [29]}]}"#),
        Outcome::Accepted,
        "30 qubits parse (and are not simulated by the check)"
    );
}

#[test]
fn qasm_import_corpus() {
    replay("qasm_import", checks::qasm_import);
}

#[test]
fn qasm_import_rejects_bad_programs_by_line() {
    use checks::qasm_import as q;
    assert_names(q(b"qreg q[1000000000];\n"), &["qasm line 1", "1000000000"]);
    assert_names(
        q(b"qreg q[2];\nh q[2];\n"),
        &["qasm line 2", "wire 2 out of range"],
    );
    assert_names(
        q(b"qreg q[2];\nfoo q[0];\n"),
        &["qasm line 2", "unsupported gate `foo`"],
    );
    assert_names(
        q(b"qreg q[1];\nrx(1/0) q[0];\n"),
        &["qasm line 2", "not finite"],
    );
    assert_names(
        q(b"qreg q[1];\nrx((pi) q[0];\n"),
        &["qasm line 2", "parentheses"],
    );
    assert_names(q(b"qreg q[2]\nh q[0]"), &["qasm line 1", "missing `;`"]);
    assert_names(q(b"gate foo a { h a;\n"), &["unterminated gate definition"]);
    assert_names(q(b"h q[0];\n"), &["gate before qreg"]);
    assert_names(
        q(b"qreg a[1];\nqreg b[1];\n"),
        &["qasm line 2", "only one qreg"],
    );
}

#[test]
fn config_toml_corpus() {
    replay("config_toml", checks::config_toml);
}

#[test]
fn config_toml_rejects_bad_configs_naming_file_and_key() {
    use checks::config_toml as c;
    let sac = include_str!("../../configs/sac.toml");
    assert_eq!(c(sac.as_bytes()), Outcome::Accepted);
    let bad = sac.replace("gamma = 0.99", "gamma = 0.99\ngama = 0.9");
    assert_names(c(bad.as_bytes()), &["fuzz.toml", "gama"]);
    let bad = sac.replacen("input = 8", "input = 7", 1);
    assert_names(c(bad.as_bytes()), &["fuzz.toml", "critic.input = 7"]);
    let bad = sac.replace("buffer_capacity = 1000000", "buffer_capacity = -1");
    assert_names(c(bad.as_bytes()), &["fuzz.toml", "buffer_capacity"]);
    let bad = sac.replacen(
        "\n[actor]\n",
        "\n[env]\nn_links = 9223372036854775807\n\n[actor]\n",
        1,
    );
    assert_names(c(bad.as_bytes()), &["fuzz.toml", "actor.input = 6"]);
    let bad = sac.replace("gamma = 0.99", "gamma = nan");
    assert_names(c(bad.as_bytes()), &["gamma", "[0, 1]"]);
    assert_names(c(b"a = [[[[[[["), &["fuzz.toml"]);
    // As the file reader sees them: a byte order mark is dropped, more than 64 MiB refused.
    assert_eq!(c(format!("\u{feff}{sac}").as_bytes()), Outcome::Accepted);
    let mut huge = sac.as_bytes().to_vec();
    huge.resize((64 << 20) + 1, b'\n');
    assert_names(c(&huge), &["67108865 bytes", "limit of 67108864 bytes"]);
}

fn campaign_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns/fuzz.toml")
}

#[test]
fn campaign_toml_corpus() {
    let path = campaign_path();
    replay("campaign_toml", |b| checks::campaign_toml(b, &path));
}

#[test]
fn campaign_toml_rejects_bad_campaigns_naming_file_and_key() {
    let c = |text: &str| checks::campaign_toml(text.as_bytes(), &campaign_path());
    let ok = "name = \"t\"\nepisodes = 3\nseeds = [4, 7]\n[[arms]]\nname = \"a\"\n\
              config = \"../configs/sac.toml\"\n";
    assert_eq!(c(ok), Outcome::Accepted);
    assert_eq!(c(&format!("\u{feff}{ok}")), Outcome::Accepted);
    assert_names(
        c(&ok.replace("episodes = 3", "episodes = 1")),
        &[
            "arms.a overrides",
            "sac.batch_size = 256",
            "never be updated",
        ],
    );
    assert_names(
        c(&format!("{ok}sac = {{ lr = nan }}\n")),
        &["arms.a overrides", "sac.lr = NaN: must be a finite number"],
    );
    assert_names(
        c(&ok.replace("sac.toml", "nope.toml")),
        &["fuzz.toml", "arms.a.config", "nope.toml"],
    );
    assert_names(
        c(&ok.replace("../configs/sac.toml", "..")),
        &["fuzz.toml", "arms.a.config"],
    );
    assert_names(
        c(&ok.replace("[4, 7]", "[4, 4]")),
        &["fuzz.toml", "seed 4 is listed twice"],
    );
    assert_names(
        c(&format!("{ok}sac = {{ batch_size = 0 }}\n")),
        &["fuzz.toml", "arms.a overrides", "batch_size"],
    );
    assert_names(
        c(&format!(
            "{ok}[[claims]]\nid = \"C\"\nstatement = \"s\"\ntests = [{{ solves = {{ arm = \"zz\" }} }}]\n"
        )),
        &["fuzz.toml", "claims.C.tests", "\"zz\""],
    );
}

/// A real checkpoint of a fresh run of a tiny config (136 parameters, empty replay memory).
fn tiny_checkpoint() -> Vec<u8> {
    use qsac::rl::env::ArmEnv;
    use qsac::rl::train::Trainer;
    let config = qsac::experiments::parse_config(
        "name = \"tiny\"\n[sac]\nbuffer_capacity = 64\nbatch_size = 8\n[env]\nmax_steps = 5\n\
         [actor]\ninput = 6\nlayers = [{ dense = { units = 4 } }]\n\
         [critic]\ninput = 8\nlayers = [{ dense = { units = 1 } }]\n",
        Path::new("tiny.toml"),
    )
    .unwrap();
    let env = ArmEnv::new(config.env.clone(), 0).unwrap();
    Trainer::new(config, env).unwrap().checkpoint_bytes()
}

#[test]
fn checkpoint_corpus() {
    replay("checkpoint", checks::checkpoint);
}

#[test]
fn checkpoint_rejects_damaged_files() {
    use checks::checkpoint as c;
    let good = tiny_checkpoint();
    assert_eq!(c(&good), Outcome::Accepted);
    for n in [0, 7, 12, 19, good.len() / 2, good.len() - 1] {
        let m = rejected(c(&good[..n]));
        assert!(m.contains("fuzz.qsac"), "{n} bytes: {m}");
    }
    assert_names(
        c(&good[..good.len() / 2]),
        &["fuzz.qsac", "damaged", "checksum"],
    );
    assert_names(c(&good[..15]), &["fuzz.qsac", "truncated"]);
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x10;
    assert_names(c(&flipped), &["fuzz.qsac", "damaged", "checksum"]);
    let mut other = good.clone();
    other[..8].copy_from_slice(b"QSACPLCY");
    assert_names(c(&other), &["fuzz.qsac", "not a qsac checkpoint"]);
    let mut old = good.clone();
    old[8..12].copy_from_slice(&1u32.to_le_bytes());
    assert_names(c(&old), &["fuzz.qsac", "version 1", "reads version 2"]);
}

#[test]
fn checkpoint_payload_corpus() {
    replay("checkpoint_payload", checks::checkpoint_payload);
}

#[test]
fn checkpoint_payload_rejects_bad_contents_behind_a_valid_checksum() {
    use checks::checkpoint_payload as c;
    let good = tiny_checkpoint();
    let payload = &good[checks::CHECKPOINT_HEADER..good.len() - checks::CHECKPOINT_TRAILER];
    assert_eq!(
        checks::seal_checkpoint(payload),
        good,
        "the hand-made seal is qsac's"
    );
    assert_eq!(c(payload), Outcome::Accepted);
    let json_len = u64::from_le_bytes(payload[..8].try_into().unwrap()) as usize;
    assert_names(c(&payload[..5]), &["fuzz.qsac", "no JSON length"]);
    let mut long = payload.to_vec();
    long[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    assert_names(
        c(&long),
        &[
            "fuzz.qsac",
            "JSON length 18446744073709551615 exceeds the file",
        ],
    );
    let mut cut = ((json_len - 1) as u64).to_le_bytes().to_vec();
    cut.extend_from_slice(&payload[8..8 + json_len - 1]);
    assert_names(c(&cut), &["fuzz.qsac", "EOF while parsing"]);
    assert_names(
        c(&payload[..8 + json_len - 1]),
        &[
            "fuzz.qsac",
            &format!("JSON length {json_len} exceeds the file"),
        ],
    );
    // One stray byte of replay rows: not a whole number of rows.
    let mut rows = payload.to_vec();
    rows.push(0);
    assert_names(c(&rows), &["fuzz.qsac", "0 replay rows", "1 bytes of rows"]);
    // Rows claimed that the file does not hold.
    let text = std::str::from_utf8(&payload[8..8 + json_len]).unwrap();
    let claimed = text.replace("\"replay_len\":0", "\"replay_len\":3");
    assert_ne!(claimed, text);
    let mut p = (claimed.len() as u64).to_le_bytes().to_vec();
    p.extend_from_slice(claimed.as_bytes());
    assert_names(c(&p), &["fuzz.qsac", "3 replay rows", "0 bytes of rows"]);
    assert_names(c(b"\x02\0\0\0\0\0\0\0{}"), &["fuzz.qsac", "missing field"]);
}
