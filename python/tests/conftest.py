"""Shared fixtures: the repository root, the committed circuit files, and the Rust CLI
(``target/release/qsac``, or ``$QSAC_BIN``) that the agreement tests compare against.

Without the CLI those tests are skipped, unless ``QSAC_REQUIRE_CLI=1`` (as ``python/ci.sh``
sets after building it), where a missing binary is a failure.
"""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = pathlib.Path(__file__).resolve().parent / "data"
CIRCUIT_FILES = sorted(DATA.glob("*.json"))


class Cli:
    """The ``qsac`` binary, run with JSON output."""

    def __init__(self, path: pathlib.Path):
        self.path = path
        help_text = subprocess.run(
            [str(path), "--help"], capture_output=True, text=True, check=True
        ).stdout
        # The benchmark command was renamed `ik-benchmark` (the old name still works for now).
        self.benchmark_cmd = "ik-benchmark" if "ik-benchmark" in help_text else "benchmark"

    def json(self, *args) -> dict:
        out = subprocess.run(
            [str(self.path), *map(str, args)], capture_output=True, text=True, check=True
        ).stdout
        return json.loads(out)

    def benchmark(self, episodes: int, seed: int) -> dict:
        return self.json(self.benchmark_cmd, "--episodes", episodes, "--seed", seed, "--json")

    def circuit_eval(self, path: pathlib.Path, method: str) -> dict:
        return self.json("circuit", "eval", path, "--method", method)


@pytest.fixture(scope="session")
def cli() -> Cli:
    path = pathlib.Path(os.environ.get("QSAC_BIN", ROOT / "target" / "release" / "qsac"))
    if not path.is_file():
        msg = f"the qsac CLI is not built at {path} (cargo build --release --bin qsac)"
        if os.environ.get("QSAC_REQUIRE_CLI") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return Cli(path)
