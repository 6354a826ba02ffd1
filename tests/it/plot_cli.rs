//! `qsac plot curve` end to end: figures from training logs (runs averaged by label), and bad
//! logs or flags refused with exit status 2 before anything is written.

use std::path::Path;
use std::process::{Command, Output};

fn qsac(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsac"))
        .args(args)
        .output()
        .unwrap()
}

fn write_log(path: &Path, returns: &[f64]) {
    let mut text = String::from("episode,steps,return,reached\n");
    for (i, r) in returns.iter().enumerate() {
        text += &format!("{},250,{r},0\n", i + 1);
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn plot_curve_draws_logs_and_refuses_bad_ones() {
    let dir = std::env::temp_dir().join(format!("qsac-plot-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b, c) = (dir.join("a.csv"), dir.join("b.csv"), dir.join("c.csv"));
    let rising: Vec<f64> = (0..300).map(|i| -200.0 + i as f64 * 0.5).collect();
    write_log(&a, &rising);
    write_log(&b, &rising.iter().map(|r| r - 10.0).collect::<Vec<_>>());
    write_log(&c, &[-50.0; 300]);
    let out = dir.join("curves");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (sa, sb, sc, so) = (s(&a), s(&b), s(&c), s(&out));
    let ok = qsac(&[
        "plot", "curve", &sa, &sb, &sc, "--label", "sac", "--label", "sac", "--label", "flat",
        "--out", &so,
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let stdout = String::from_utf8_lossy(&ok.stdout);
    assert!(
        stdout.contains("sac: 2 run(s)") && stdout.contains("flat: 1 run(s)"),
        "{stdout}"
    );
    for ext in ["png", "svg"] {
        let f = dir.join(format!("curves.{ext}"));
        assert!(
            std::fs::metadata(&f).unwrap().len() > 1000,
            "{}",
            f.display()
        );
    }
    let svg = std::fs::read_to_string(dir.join("curves.svg")).unwrap();
    assert!(svg.contains("deterministic benchmark") && svg.contains("flat"));

    // Bad input: exit 2, a message naming the file and row, nothing written.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "episode,steps,return\n1,250,-3\n2,250,nan\n").unwrap();
    let nocol = dir.join("nocol.csv");
    std::fs::write(&nocol, "episode,steps\n1,250\n").unwrap();
    let fresh = s(&dir.join("fresh"));
    let cases: [(Vec<String>, &str); 4] = [
        (vec![s(&bad)], "bad.csv: row 3: `return` is \"nan\""),
        (vec![s(&nocol)], "nocol.csv: no `return` column"),
        (
            vec![
                sa.clone(),
                "--label".into(),
                "x".into(),
                "--label".into(),
                "y".into(),
            ],
            "2 --label values for 1 logs",
        ),
        (
            vec![sa.clone(), "--window".into(), "0".into()],
            "--window must be at least 1",
        ),
    ];
    for (args, want) in cases {
        let mut all = vec!["plot".to_string(), "curve".into()];
        all.extend(args);
        all.extend(["--out".to_string(), fresh.clone()]);
        let refs: Vec<&str> = all.iter().map(String::as_str).collect();
        let o = qsac(&refs);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{refs:?}: {err}");
        assert!(err.contains(want), "{refs:?}: {err}");
        assert!(!dir.join("fresh.png").exists() && !dir.join("fresh.svg").exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
