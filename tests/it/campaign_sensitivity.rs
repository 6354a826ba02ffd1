//! The campaign features the sensitivity study needs, end to end on tiny campaigns: arms
//! borrowed from another campaign (counted and run as that campaign's cells), per-arm episodes
//! and seeds, arm-major order, both readings of "solved" on a constructed log, staleness over
//! every recorded setting, `--rerun-stale` and a paused cell after a config edit, the report's
//! refusal to replace a report of more fresh cells, follow-up rules, post hoc tests and the
//! "what the verdicts depend on" table; and the shipped `campaigns/sensitivity.toml`.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use qsac::experiments::campaign::cell::{CellOptions, Provenance, read_cell, run_cell};
use qsac::experiments::campaign::readings::{Reading, at_horizon, first_pass_after};
use qsac::experiments::campaign::report::{
    ReportError, Verdict, depends_on, follow_up_outcomes, judge, write_report,
};
use qsac::experiments::campaign::runner::{
    RunOptions, fingerprints, run_campaign, single_thread_pool, status,
};
use qsac::experiments::campaign::spec::{ClaimTest, Metric};
use qsac::experiments::campaign::{Campaign, CampaignDirs, CellRun, CellState};
use qsac::rl::train::EpisodeLog;

use super::campaign::{all, configs, qsac, records, setup, tiny};

/// A campaign borrowing `lender.toml`'s `sac` as its base arm (seed 0), with a variant of its
/// own that trains 5 episodes (2 past the verdict horizon of 3) at seeds 0 and 1.
fn borrower(extra_base: &str, extra_variant: &str) -> String {
    format!(
        r#"
name = "borrower"
episodes = 3
seeds = [0]
eval_episodes = 4
reference_episodes = 40
order = "arms"
[overrides]
sac = {{ batch_size = 16, warmup_steps = 100 }}
[[arms]]
name = "base"
from = {{ campaign = "lender.toml", arm = "sac" }}
{extra_base}
[[arms]]
name = "longer"
config = "{sac}"
episodes = 5
seeds = [0, 1]
base = "base"
{extra_variant}
[[claims]]
id = "C"
statement = "the base solves"
tests = [{{ solves = {{ arm = "base" }} }}]
"#,
        sac = configs().join("sac.toml").display(),
    )
}

/// `dir` holding `lender.toml` (the tiny campaign) and `borrower.toml` with `text`.
fn lender_and_borrower(tag: &str, text: &str) -> (PathBuf, Campaign, CampaignDirs) {
    let (dir, _, _) = setup(tag, &tiny("lender", ""));
    std::fs::rename(dir.join("campaign.toml"), dir.join("lender.toml")).unwrap();
    std::fs::write(dir.join("borrower.toml"), text).unwrap();
    let c = Campaign::load(&dir.join("borrower.toml")).unwrap();
    let dirs = CampaignDirs::new(
        &c,
        &dir.join("results/campaigns"),
        &dir.join("runs/campaigns"),
    );
    (dir, c, dirs)
}

#[test]
fn a_borrowed_arm_is_its_lenders_cells_and_a_longer_arm_is_read_at_the_horizon() {
    let (dir, c, dirs) = lender_and_borrower("borrow", &borrower("", ""));
    // Arm-major: the base's one seed, then the variant's two.
    let cells: Vec<(usize, u64)> = c.cells().iter().map(|c| (c.arm, c.seed)).collect();
    assert_eq!(cells, vec![(0, 0), (1, 0), (1, 1)]);
    assert_eq!(c.cells_declared(), 3);
    assert_eq!(c.arms[1].config.train.episodes, 5);
    let r = run_campaign(&c, &dirs, &all()).unwrap();
    assert_eq!(r.finished.len(), 3, "{r:?}");
    // The borrowed cell was written as the lender's own cell, not the borrower's.
    let lent = dir.join("results/campaigns/lender/sac/seed0");
    let rec = read_cell(&lent).unwrap();
    assert_eq!(rec.summary.campaign, "lender");
    assert!(!dir.join("results/campaigns/borrower/base").exists());
    let lender = Campaign::load(&dir.join("lender.toml")).unwrap();
    let lender_dirs = CampaignDirs::new(
        &lender,
        &dir.join("results/campaigns"),
        &dir.join("runs/campaigns"),
    );
    let (_, lender_states) = status(&lender, &lender_dirs, &fingerprints(&lender).unwrap());
    assert!(lender_states[0].1.is_done(), "{:?}", lender_states[0].1);
    let (rows, states) = status(&c, &dirs, &fingerprints(&c).unwrap());
    assert!(states.iter().all(|(_, s)| s.is_done()));
    assert!(rows[0].arm.contains("from lender"), "{}", rows[0].arm);
    // Run again: nothing to do, in either campaign.
    let again = run_campaign(&c, &dirs, &all()).unwrap();
    assert!(again.finished.is_empty() && again.failed.is_empty());

    // The longer arm trained 5 episodes; at the horizon of 3 its statistics are the first 3's.
    let long = read_cell(&dirs.cell(&c, c.cell(1).unwrap())).unwrap();
    assert_eq!(long.returns.len(), 5);
    assert_eq!(long.summary.config.train.episodes, 5);
    let cut = at_horizon(&long, 3, Reading::FirstWindow);
    assert_eq!(cut.returns, long.returns[..3].to_vec());
    assert_eq!(cut.summary.episodes, 3);
    let mean3 = long.returns[..3].iter().sum::<f64>() / 3.0;
    assert!((cut.summary.last1000_mean_return - mean3).abs() < 1e-12);
    assert!((cut.summary.mean_return_all - mean3).abs() < 1e-12);

    // The report counts the borrowed cell, and says when the longer arm passes after the
    // horizon (never, in 5 episodes), with the rliable statistics and the profile figure.
    let report = write_report(&c, &dirs, &fingerprints(&c).unwrap(), false).unwrap();
    assert_eq!(report.cells_done, 3);
    assert_eq!(report.arms[0].borrowed_from.as_deref(), Some("lender"));
    assert_eq!(
        report.arms[1].first_pass_after_horizon,
        vec![(0, None), (1, None)]
    );
    let iqm = report.arms[1].final_mean_iqm.unwrap();
    assert!(iqm.lo <= iqm.value && iqm.value <= iqm.hi);
    let md = std::fs::read_to_string(dirs.results.join("README.md")).unwrap();
    for section in [
        "## Solved: both readings",
        "## Past the verdict horizon",
        "## RL reporting conventions (rliable)",
        "## What the verdicts depend on",
        "base (from `lender`)",
    ] {
        assert!(md.contains(section), "{section}");
    }
    for ext in ["png", "svg"] {
        assert!(
            dirs.results
                .join(format!("figures/performance_profile.{ext}"))
                .exists()
        );
    }
}

#[test]
fn bad_borrowing_and_arm_keys_name_the_file_and_the_key() {
    let (dir, _, _) = lender_and_borrower("borrow-bad", &borrower("", ""));
    // A lender that borrows itself would allow circles.
    std::fs::write(
        dir.join("chain.toml"),
        borrower("", "").replace("lender.toml", "borrower.toml"),
    )
    .unwrap();
    let good = borrower("", "");
    let cases = [
        (
            good.replace("arm = \"sac\"", "arm = \"nope\""),
            "arms.base.from",
            "\"nope\"",
        ),
        (borrower("seeds = [0, 7]", ""), "arms.base.from", "seed 7"),
        (
            good.replace("episodes = 3\n", "episodes = 4\n"),
            "arms.base.from",
            "episodes is 4 here",
        ),
        (
            good.replace("eval_episodes = 4", "eval_episodes = 5"),
            "arms.base.from",
            "eval_episodes",
        ),
        (
            borrower("sac = { lr = 1e-3 }", ""),
            "arms.base.from",
            "borrowed arm",
        ),
        (
            borrower("config = \"x.toml\"", ""),
            "arms.base",
            "both config and from",
        ),
        (
            good.replace("base = \"base\"", "base = \"bse\""),
            "arms.longer.base",
            "\"bse\"",
        ),
        (
            good.replace("episodes = 5", "episodes = 2"),
            "arms.longer.episodes",
            "fewer than",
        ),
        (
            good.replace("seeds = [0, 1]", "seeds = [1, 1]"),
            "arms.longer.seeds",
            "twice",
        ),
        (
            good.replace("borrower.toml", "x")
                .replace("lender.toml", "chain.toml"),
            "arms.base.from",
            "borrows arms itself",
        ),
        (
            good.replace("order = \"arms\"", "order = \"random\""),
            "order",
            "random",
        ),
    ];
    for (text, key, why) in cases {
        let e = Campaign::parse(&text, &dir.join("borrower.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(key) && e.contains(why) && e.contains("borrower.toml"),
            "{key} / {why}: {e}"
        );
    }
    // The command line exits 2 on it too, before any work.
    std::fs::write(
        dir.join("bad.toml"),
        good.replace("arm = \"sac\"", "arm = \"nope\""),
    )
    .unwrap();
    let out = qsac(&dir, &["campaign", "status", "bad.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("arms.base.from"));
}

#[test]
fn both_readings_of_solved_and_the_first_pass_after_the_horizon_on_a_constructed_log() {
    let (_d, c, dirs) = setup("readings", &tiny("t", ""));
    let opts = RunOptions {
        arms: vec![0],
        ..all()
    };
    run_campaign(&c, &dirs, &opts).unwrap();
    let mut rec = read_cell(&dirs.cell(&c, c.cell(0).unwrap())).unwrap();
    // mu - sigma = -30. Episodes 1-1500 fail with return -60; the rest return -25 and reach
    // the target, except 20 failures at 4500-4519 (return -25).
    rec.summary.reference.mu = -20.0;
    rec.summary.reference.sigma = 10.0;
    rec.returns = (1..=6000)
        .map(|e| if e <= 1500 { -60.0 } else { -25.0 })
        .collect();
    rec.reached = (1..=6000)
        .map(|e| e > 1500 && !(4500..=4519).contains(&e))
        .collect();
    // First window: at most 10 failures, so it starts at 1491 at the earliest: ends at 2490.
    let first = at_horizon(&rec, 5000, Reading::FirstWindow);
    assert_eq!(first.summary.solved_at, Some(2490));
    assert_eq!(first.summary.solved_at_strict, Some(2490));
    assert_eq!(first.summary.last1000_failed, 20);
    assert_eq!(first.summary.failed_total, 1520);
    // The same as the training code's criterion on the same log.
    let log: Vec<EpisodeLog> = rec.returns[..5000]
        .iter()
        .zip(&rec.reached)
        .enumerate()
        .map(|(i, (&ret, &reached))| EpisodeLog {
            episode: i + 1,
            steps: 30,
            ret,
            reached,
            wall_s: 0.0,
            critic_loss: None,
            actor_loss: None,
        })
        .collect();
    let crit = rec.summary.reference.criterion();
    assert_eq!(crit.first_solved(&log), Some(2490));
    // The final window, 4001-5000, holds all 20 failures: not solved.
    let last = at_horizon(&rec, 5000, Reading::FinalWindow);
    assert_eq!(last.summary.solved_at, None);
    assert!(!crit.holds(&log));
    // After 5000: a window starting at 4510 or later holds at most 10 of them: ends at 5509.
    assert_eq!(first_pass_after(&rec, 5000), Some(5509));
    // A final window that passes is read as solved at the horizon.
    rec.reached = vec![true; 6000];
    let last = at_horizon(&rec, 5000, Reading::FinalWindow);
    assert_eq!(last.summary.solved_at, Some(5000));
}

fn reload(dir: &Path, text: &str) -> Campaign {
    std::fs::write(dir.join("campaign.toml"), text).unwrap();
    Campaign::load(&dir.join("campaign.toml")).unwrap()
}

#[test]
fn edited_evaluation_reference_or_config_make_cells_stale_and_rerun_stale_replaces_them() {
    let text = tiny("t", "");
    let (dir, c, dirs) = setup("stale2", &text);
    assert_eq!(run_campaign(&c, &dirs, &all()).unwrap().finished.len(), 4);
    let cell0 = dirs.cell(&c, c.cell(0).unwrap());
    let csv_before = std::fs::read(cell0.join("episodes.csv")).unwrap();

    // Another evaluation length: stale, named; --rerun-stale evaluates again from the
    // finished checkpoint: the training is the same, the evaluation has 5 episodes.
    let eval5 = text.replace("eval_episodes = 4", "eval_episodes = 5");
    let edited = reload(&dir, &eval5);
    let prints = fingerprints(&edited).unwrap();
    let (_, states) = status(&edited, &dirs, &prints);
    assert!(
        states.iter().all(
            |(_, s)| matches!(s, CellState::Stale(_, why) if why.contains("evaluated over 4"))
        ),
        "{:?}",
        states[0].1
    );
    let rerun = RunOptions {
        rerun_stale: true,
        ..all()
    };
    let r = run_campaign(&edited, &dirs, &rerun).unwrap();
    assert!(r.failed.is_empty() && r.finished.len() == 4, "{r:?}");
    let rec = read_cell(&cell0).unwrap();
    assert_eq!(rec.eval_returns.len(), 5);
    assert_eq!(
        std::fs::read(cell0.join("episodes.csv")).unwrap(),
        csv_before
    );

    // Another reference length: stale.
    let ref41 = eval5.replace("reference_episodes = 40", "reference_episodes = 41");
    let edited = reload(&dir, &ref41);
    let (_, states) = status(&edited, &dirs, &fingerprints(&edited).unwrap());
    assert!(matches!(&states[0].1, CellState::Stale(_, why) if why.contains("reference has 40")));

    // Another config: the finished run's checkpoint cannot resume it. --rerun-stale moves
    // it aside and trains again (it failed with "written for another config" before).
    let rho = eval5.replace("warmup_steps = 100", "warmup_steps = 100, rho = 0.99");
    let edited = reload(&dir, &rho);
    let r = run_campaign(&edited, &dirs, &rerun).unwrap();
    assert!(r.failed.is_empty() && r.finished.len() == 4, "{r:?}");
    let (_, states) = status(&edited, &dirs, &fingerprints(&edited).unwrap());
    assert!(states.iter().all(|(_, s)| s.is_done()));
    let names = |d: &Path| -> Vec<String> {
        std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    };
    let work0 = dirs.work_cell(&edited, edited.cell(0).unwrap());
    assert!(
        names(&work0)
            .iter()
            .any(|n| n.starts_with("checkpoint.qsac.other-config-")),
        "{:?}",
        names(&work0)
    );
    // Both replaced cell directories are kept beside the new one.
    let kept = names(cell0.parent().unwrap())
        .iter()
        .filter(|n| n.starts_with(".seed0.replaced-"))
        .count();
    assert!(kept >= 1, "{:?}", names(cell0.parent().unwrap()));
}

#[test]
fn a_paused_cell_under_another_config_is_shown_as_restarting_and_run_starts_it_again() {
    let text = tiny("t", "");
    let (dir, c, dirs) = setup("restart", &text);
    let prints = fingerprints(&c).unwrap();
    let provenance = Provenance::detect();
    let cell = c.cell(0).unwrap();
    let past = CellOptions {
        fingerprint: &prints[cell.arm],
        deadline: Some(SystemTime::UNIX_EPOCH),
        stop: None,
        rerun_stale: false,
        provenance: &provenance,
        threads: 1,
    };
    let r = single_thread_pool().install(|| run_cell(&c, &dirs, cell, &past, &mut |_| {}));
    assert!(matches!(r.unwrap(), CellRun::Paused(1)));
    let edited = reload(
        &dir,
        &text.replace("warmup_steps = 100", "warmup_steps = 100, rho = 0.99"),
    );
    // Other tests of this binary fork processes, which for a moment hold the lock (see the
    // campaign tests): look again briefly.
    let prints = fingerprints(&edited).unwrap();
    let restart = (0..50).any(|_| {
        let s = &status(&edited, &dirs, &prints).1[0].1;
        let ok = matches!(s, CellState::Restart(p) if p.episodes == 1);
        if !ok {
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        ok
    });
    assert!(restart, "{:?}", status(&edited, &dirs, &prints).1[0].1);
    let (rows, _) = status(&edited, &dirs, &prints);
    assert_eq!((rows[0].paused, rows[0].todo), (0, 2), "{rows:?}");
    let r = run_campaign(&edited, &dirs, &all()).unwrap();
    assert!(r.failed.is_empty() && r.finished.len() == 4, "{r:?}");
    let rec = read_cell(&dirs.cell(&edited, cell)).unwrap();
    assert_eq!(rec.summary.config.sac.rho, 0.99);
}

#[test]
fn a_report_of_more_fresh_cells_is_kept_unless_forced() {
    let text = tiny("t", "");
    let (dir, c, dirs) = setup("force", &text);
    run_campaign(&c, &dirs, &all()).unwrap();
    let prints = fingerprints(&c).unwrap();
    let r = write_report(&c, &dirs, &prints, false).unwrap();
    assert_eq!(r.cells_done, 4);
    let readme = dirs.results.join("README.md");
    let before = std::fs::read(&readme).unwrap();
    // Every cell stale under the edited file: the report would count none.
    let edited = reload(
        &dir,
        &text.replace("eval_episodes = 4", "eval_episodes = 5"),
    );
    let prints = fingerprints(&edited).unwrap();
    match write_report(&edited, &dirs, &prints, false) {
        Err(ReportError::WouldLoseCells { before, now, .. }) => assert_eq!((before, now), (4, 0)),
        other => panic!("{:?}", other.map(|r| r.cells_done)),
    }
    assert_eq!(std::fs::read(&readme).unwrap(), before);
    let out = qsac(&dir, &["campaign", "report", "campaign.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(2) && err.contains("--force") && err.contains("counts 4"),
        "{err}"
    );
    assert_eq!(std::fs::read(&readme).unwrap(), before);
    let r = write_report(&edited, &dirs, &prints, true).unwrap();
    assert_eq!(r.cells_done, 0);
    assert_ne!(std::fs::read(&readme).unwrap(), before);
}

#[test]
fn follow_ups_post_hoc_tests_and_the_dependence_table_follow_their_rules() {
    let sac = configs().join("sac.toml");
    let text = format!(
        r#"
name = "f"
episodes = 3
seeds = [0, 1, 2, 3, 4]
eval_episodes = 4
reference_episodes = 40
[overrides]
sac = {{ batch_size = 16, warmup_steps = 100 }}
[[arms]]
name = "base"
config = "{s}"
[[arms]]
name = "v1"
config = "{s}"
sac = {{ critic_lr = 1e-3 }}
base = "base"
[[arms]]
name = "v2"
config = "{s}"
sac = {{ critic_lr = 3e-3 }}
base = "base"
[[claims]]
id = "C"
statement = "the base solves"
tests = [{{ solves = {{ arm = "base" }} }}]
[[claims]]
id = "D"
statement = "v1 is like its base"
tests = [{{ similar = {{ arms = ["v1", "base"], metric = "final_std" }} }}]
[[post_hoc]]
id = "P"
statement = "v1 is not steadier than the base"
tests = [{{ not_lower = {{ arm = "v1", than = "base", metric = "final_std" }} }}]
[[follow_ups]]
id = "F"
rule = "a variant that solves at least 2 gets seeds 5-6"
arms = ["v1", "v2"]
min_solved = 2
add_seeds = [5, 6]
also = "and a Full QSAC arm"
"#,
        s = sac.display()
    );
    let (_d, c, dirs) = setup("follow", &text);
    assert_eq!(c.post_hoc.len(), 1);
    let opts = RunOptions {
        arms: vec![0],
        ..all()
    };
    // One real cell, copied with its flags and statistics set by hand.
    let cell = c.cell(0).unwrap();
    run_cell(
        &c,
        &dirs,
        cell,
        &CellOptions {
            fingerprint: &fingerprints(&c).unwrap()[0],
            deadline: None,
            stop: None,
            rerun_stale: opts.rerun_stale,
            provenance: &Provenance::detect(),
            threads: 1,
        },
        &mut |_| {},
    )
    .unwrap();
    let one = read_cell(&dirs.cell(&c, cell)).unwrap();
    let base = records(&one, &[false; 5], &[10.0, 11.0, 12.0, 13.0, 14.0]);
    let v1 = records(&one, &[true; 5], &[30.0, 31.0, 32.0, 33.0, 34.0]);
    // v2: one of three finished cells solved, two to go: undecided.
    let v2 = records(&one, &[true, false, false], &[1.0; 3]);
    let cells = |name: &str| match name {
        "base" => base.clone(),
        "v1" => v1.clone(),
        "v2" => v2.clone(),
        _ => Vec::new(),
    };
    let f = &follow_up_outcomes(&c, &cells)[0];
    assert_eq!(f.triggered, vec!["v1".to_string()]);
    assert!(f.lines[0].contains("solved 5 of 5") && f.lines[0].contains("seeds 5, 6 of v1"));
    assert!(f.lines[0].contains("and a Full QSAC arm"));
    assert!(f.lines[1].contains("not yet decided"), "{}", f.lines[1]);
    // v2 with all five finished and one solved: it cannot trigger.
    let v2_done = records(&one, &[true, false, false, false, false], &[1.0; 5]);
    let cells_done = |name: &str| match name {
        "v2" => v2_done.clone(),
        n => cells(n),
    };
    let f = &follow_up_outcomes(&c, &cells_done)[0];
    assert!(f.lines[1].contains("not triggered"), "{}", f.lines[1]);

    // C: the base solves 0/5 (contradicted); with v1 in its place 5/5 (supported), with v2
    // 1/3 (inconclusive). D names a variant: not substituted.
    let table = depends_on(&c, &cells, 2.0);
    assert_eq!(table.len(), 2);
    assert_eq!(table[0].variant, "v1");
    assert_eq!(
        table[0].verdicts,
        vec![("C".into(), Some(Verdict::Supported)), ("D".into(), None)]
    );
    assert_eq!(
        table[1].verdicts[0],
        ("C".into(), Some(Verdict::Inconclusive))
    );

    // not_lower: v1's spreads (30..34) are not lower than the base's (10..14): supported; the
    // base's are lower than v1's, p < 1e-6: contradicted.
    let not_lower = |arm: &str, than: &str| ClaimTest::NotLower {
        arm: arm.into(),
        than: than.into(),
        metric: Metric::FinalStd,
    };
    let o = judge(&not_lower("v1", "base"), &cells, 2.0);
    assert_eq!(o.verdict, Verdict::Supported, "{}", o.detail);
    let o = judge(&not_lower("base", "v1"), &cells, 2.0);
    assert_eq!(o.verdict, Verdict::Contradicted, "{}", o.detail);
    assert!(o.detail.contains("p = 0.0000"), "{}", o.detail);
    // Welch on 10..14 against 10.5..14.5: t = -0.5, df = 8, two-sided p = 0.6305, so the
    // one-sided p of "lower" is half of it: not significant, supported.
    let near = records(&one, &[false; 5], &[10.5, 11.5, 12.5, 13.5, 14.5]);
    let near_cells = |name: &str| match name {
        "v1" => near.clone(),
        n => cells(n),
    };
    let o = judge(&not_lower("base", "v1"), &near_cells, 2.0);
    assert_eq!(o.verdict, Verdict::Supported);
    assert!(o.detail.contains("p = 0.315"), "{}", o.detail);
}

#[test]
fn the_shipped_sensitivity_campaign_lists_its_cells_cheapest_first_all_to_do() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let c = Campaign::load(&root.join("campaigns/sensitivity.toml")).unwrap();
    let order: Vec<&str> = {
        let mut v: Vec<&str> = Vec::new();
        for cell in c.cells() {
            let n = c.arms[cell.arm].name.as_str();
            if v.last() != Some(&n) {
                v.push(n);
            }
        }
        v
    };
    assert_eq!(
        order,
        [
            "sac",
            "qsac_critic",
            "full_qsac",
            "sac_3k",
            "sac_270k",
            "qsac_critic_standin",
            "qsac_critic_8x5",
            "qsac_critic_clr1e-3",
            "qsac_critic_clr3e-3",
            "qsac_critic_tfq_readout",
            "full_qsac_tfq_readout",
            "full_qsac_10k",
            "qsac_critic_8x40",
            "qsac_critic_b256",
            "full_qsac_b256",
        ]
    );
    // 42 declared, plus follow-up F1's five (seeds 3-4 of the S3 arm, Full QSAC with its critic).
    assert_eq!(c.cells().len(), 47);
    // The base arms are the paper campaign's, at batch 32; S6's are the batch-256 campaign's.
    let arm = |n: &str| &c.arms[c.arm_index(n).unwrap()];
    assert_eq!(
        arm("qsac_critic").lender.as_ref().unwrap().campaign.name,
        "paper"
    );
    assert_eq!(arm("qsac_critic").config.sac.batch_size, 32);
    assert_eq!(arm("qsac_critic_b256").config.sac.batch_size, 256);
    assert_eq!(arm("qsac_critic_clr3e-3").config.sac.critic_lr, Some(3e-3));
    assert_eq!(arm("full_qsac_10k").episodes, 10_000);
    assert_eq!(c.episodes, 5000);
    // With no cells on disk, status lists every cell as to do.
    let tmp = std::env::temp_dir().join(format!("qsac-sensitivity-{}", std::process::id()));
    let results = tmp.join("results");
    let runs = tmp.join("runs");
    let out = qsac(
        root,
        &[
            "campaign",
            "status",
            "campaigns/sensitivity.toml",
            "--results",
            results.to_str().unwrap(),
            "--runs",
            runs.to_str().unwrap(),
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("0/47 cells done"), "{text}");
    assert!(text.contains("follow-up F1"), "{text}");
    assert!(
        text.contains("qsac_critic_b256 (from paper_b256)"),
        "{text}"
    );
    assert!(!results.exists());
}
