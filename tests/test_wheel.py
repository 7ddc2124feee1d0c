"""The built wheel installs and works where no Rust toolchain exists.

Runs only when asked, because the release build it needs takes minutes:

    bash scripts/build-wheels.sh dist
    MARES_EA_WHEEL=$(ls dist/*_x86_64.whl) python -m pytest tests/test_wheel.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

WHEEL = os.environ.get("MARES_EA_WHEEL")

pytestmark = pytest.mark.skipif(
    not WHEEL, reason="set MARES_EA_WHEEL to a built wheel (scripts/build-wheels.sh)"
)

# Run in the fresh environment: the design and a sweep exercise the compiled core end to end.
SMOKE = textwrap.dedent(
    """
    import sys
    import numpy as np
    import mares_ea as ea
    from mares_ea import mares

    assert ea.__file__.startswith(sys.prefix), ea.__file__
    design = mares.paper_design()
    np.testing.assert_allclose(
        np.sort_complex(design.eigenvalues), np.sort_complex(mares.PAPER_EIGENVALUES), rtol=1e-9
    )
    result = ea.monte_carlo(design, mares.uncertainty(relative=0.2), scenario="slope",
                            n_samples=1000, seed=0)
    summary = result.summary()
    assert result.parameters.shape == (1000, len(mares.PARAMETER_NAMES))
    assert all(column.shape == (1000,) for column in result.metrics.values())
    assert 0.0 < summary.probability_stable <= 1.0
    print(ea.__version__, summary.probability_stable)
    """
)


def test_wheel_installs_and_runs_without_cargo(tmp_path: Path):
    wheel = Path(WHEEL or "").resolve()
    assert wheel.is_file(), f"MARES_EA_WHEEL={WHEEL} is not a file"
    # Keep only the directories of the interpreter and the system tools: no cargo, no rustc.
    path = os.pathsep.join(
        d
        for d in os.environ["PATH"].split(os.pathsep)
        if d and not (Path(d) / "cargo").exists() and not (Path(d) / "rustc").exists()
    )
    assert shutil.which("cargo", path=path) is None
    env = {k: v for k, v in os.environ.items() if not k.startswith(("CARGO", "RUSTUP"))}
    env["PATH"] = path

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env)
    python = str(venv / "bin" / "python")
    # --only-binary: the dependencies as wheels too, so nothing can fall back to a build.
    subprocess.run(
        [python, "-m", "pip", "install", "--quiet", "--only-binary", ":all:", str(wheel)],
        check=True,
        env=env,
    )
    run = subprocess.run(
        [python, "-c", SMOKE],
        cwd=tmp_path,  # not the repository, whose python/ must not shadow the installed package
        env=env,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    version = run.stdout.split()[0]
    assert wheel.name.startswith(f"mares_ea-{version}-")
