"""Every example in examples/ runs, in its quick mode, from a directory of its own."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.py"))


def test_there_are_examples():
    assert len(EXAMPLES) >= 5


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.stem for e in EXAMPLES])
def test_example_runs_in_quick_mode(example, tmp_path):
    env = {**os.environ, "MARES_EA_EXAMPLE_QUICK": "1", "MPLBACKEND": "Agg"}
    # Another working directory than the repository's: no example may depend on it.
    run = subprocess.run(
        [sys.executable, str(example)], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    for name in re.findall(
        r"[\w.-]+\.(?:png|json)",
        "\n".join(line for line in run.stdout.splitlines() if line.startswith("wrote")),
    ):
        assert (tmp_path / name).stat().st_size > 0, name
