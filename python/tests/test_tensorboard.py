"""TensorBoard event files of `qsac train --tensorboard DIR`, read back by TensorBoard's own
reader (skipped without the tensorboard package): every scalar of every episode, equal (to
float32) to the run's log.csv."""

import csv
import subprocess

import pytest

event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")

from conftest import ROOT


def test_train_events_read_back_by_tensorboard(cli, tmp_path):
    out, tb = tmp_path / "run", tmp_path / "tb"
    # Six episodes of classical SAC at batch 32: past the 1000 warm-up steps, so the last
    # episodes have losses; a two-episode benchmark keeps the solved test's reference quick.
    subprocess.run(
        [
            str(cli.path), "train", "--config", str(ROOT / "configs" / "sac.toml"),
            "--episodes", "6", "--batch-size", "32", "--benchmark-episodes", "2",
            "--out", str(out), "--tensorboard", str(tb), "--quiet",
        ],
        check=True, capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    runs = sorted(p.name for p in tb.iterdir())
    assert runs == ["sac_seed0"]
    acc = event_accumulator.EventAccumulator(str(tb / "sac_seed0"))
    acc.Reload()
    with open(out / "log.csv") as f:
        log = list(csv.DictReader(f))
    assert len(log) == 6

    def scalars(tag):
        return {e.step: e.value for e in acc.Scalars(tag)}

    tags = set(acc.Tags()["scalars"])
    every = {"episode/return", "episode/steps", "episode/failed", "episode/failed_fraction_100",
             "train/alpha", "time/steps_per_s"}  # fmt: skip
    assert every | {"loss/critic", "loss/actor"} <= tags, tags
    for tag in every - {"time/steps_per_s"}:
        assert sorted(scalars(tag)) == list(range(1, 7)), tag
    rows = {int(r["episode"]): r for r in log}
    for step, v in scalars("episode/return").items():
        assert v == pytest.approx(float(rows[step]["return"]), rel=1e-6)
    for step, v in scalars("episode/steps").items():
        assert v == int(rows[step]["steps"])
    for step, v in scalars("episode/failed").items():
        assert v == 1 - int(rows[step]["reached"])
    assert all(v == pytest.approx(0.2) for v in scalars("train/alpha").values())
    learning = {e for e, r in rows.items() if r["critic_loss"]}
    assert learning, "no episode updated: the run is too short for this test"
    assert set(scalars("loss/critic")) == learning
    for step, v in scalars("loss/critic").items():
        assert v == pytest.approx(float(rows[step]["critic_loss"]), rel=1e-6)
    for step, v in scalars("loss/actor").items():
        assert v == pytest.approx(float(rows[step]["actor_loss"]), rel=1e-6, abs=1e-6)
    assert all(v > 0 for v in scalars("time/steps_per_s").values())
