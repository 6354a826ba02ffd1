"""The examples under python/examples: each one's --help carries its whole docstring (it was
cut after the first line, mid-sentence)."""

import ast
import pathlib
import subprocess
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def _docstring(path):
    return ast.get_docstring(ast.parse(path.read_text()), clean=True)


@pytest.mark.parametrize("name", ["sb3_sac_arm.py", "torch_hybrid.py"])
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
