"""docs/python.md runs as written: its Python blocks, in order, in one namespace (torch is
needed for its QuantumLayer block)."""

import re

import pytest

from conftest import ROOT


def test_docs_python_md_runs():
    pytest.importorskip("torch")
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 4, "docs/python.md lost its examples"
    ns: dict = {}
    exec(compile("\n".join(blocks), "docs/python.md", "exec"), ns)
    assert ns["circ"].n_params == 27 and ns["circ"].n_inputs == 4
    assert ns["loss"].item() < 1.0
    assert ns["stats"]["failed"] >= 0 and ns["stats"]["return"]["count"] == 100
