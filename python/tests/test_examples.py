"""The examples under python/examples: each one's --help carries its whole docstring (it was
cut after the first line, mid-sentence), and sb3_quantum_actor.py runs its comparison on a
tiny budget."""

import ast
import pathlib
import subprocess
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def _docstring(path):
    return ast.get_docstring(ast.parse(path.read_text()), clean=True)


@pytest.mark.parametrize("name", ["sb3_sac_arm.py", "sb3_quantum_actor.py", "torch_hybrid.py"])
def test_help_shows_the_whole_docstring(name):
    pytest.importorskip("torch")
    if name.startswith("sb3"):
        pytest.importorskip("stable_baselines3")
    path = EXAMPLES / name
    out = subprocess.run(
        [sys.executable, str(path), "--help"], check=True, capture_output=True, text=True
    ).stdout
    first_paragraph = _docstring(path).split("\n\n")[0]
    assert first_paragraph in out, out
    assert first_paragraph.rstrip().endswith("."), first_paragraph
    assert "Run:" in out


def test_sb3_quantum_actor_compares_on_a_tiny_budget(cli):
    pytest.importorskip("stable_baselines3")
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / "sb3_quantum_actor.py"), "--steps", "1200", "--seeds", "0",
         "--qsac", str(cli.path)],
        check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    rows = [line for line in out.splitlines() if line.startswith("| ") and "| 0 |" in line]
    assert [r.split("|")[1].strip() for r in rows] == [
        "SB3 SAC + QuantumLayer actor",
        "qsac qsac_actor (Rust)",
    ], out
    for r in rows:
        episodes = int(r.split("|")[3])
        assert 4 <= episodes <= 1200, r  # 1200 steps of at most 250 steps an episode
