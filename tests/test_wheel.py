"""The release artefacts install into a fresh environment and work: the wheel where no
Rust toolchain exists, the sdist by building from source.

Run only when asked, because the release build they need takes minutes:

    bash scripts/build-wheels.sh dist
    MARES_EA_WHEEL=$(ls dist/*_x86_64.whl) MARES_EA_SDIST=$(ls dist/*.tar.gz) \\
        python -m pytest tests/test_wheel.py
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
WHEEL = os.environ.get("MARES_EA_WHEEL")
SDIST = os.environ.get("MARES_EA_SDIST")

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


def install_and_smoke(artefact: Path, venv: Path, env: dict[str, str], *pip: str) -> str:
    """Install ``artefact`` into a new venv and run the smoke test from outside the
    repository (whose python/ must not shadow the installed package); its version."""
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=env)
    python = str(venv / "bin" / "python")
    subprocess.run(
        [python, "-m", "pip", "install", "--quiet", *pip, str(artefact)], check=True, env=env
    )
    run = subprocess.run([python, "-c", SMOKE], cwd=venv, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return run.stdout.split()[0]


@pytest.mark.skipif(not WHEEL, reason="set MARES_EA_WHEEL to a built wheel")
def test_wheel_installs_and_runs_without_cargo(tmp_path: Path):
    wheel = Path(WHEEL or "").resolve()
    assert wheel.is_file(), f"MARES_EA_WHEEL={WHEEL} is not a file"
    # Keep only the directories without cargo or rustc.
    path = os.pathsep.join(
        d
        for d in os.environ["PATH"].split(os.pathsep)
        if d and not (Path(d) / "cargo").exists() and not (Path(d) / "rustc").exists()
    )
    assert shutil.which("cargo", path=path) is None
    env = {k: v for k, v in os.environ.items() if not k.startswith(("CARGO", "RUSTUP"))}
    env["PATH"] = path
    # --only-binary: the dependencies as wheels too, so nothing can fall back to a build.
    version = install_and_smoke(wheel, tmp_path / "venv", env, "--only-binary", ":all:")
    assert wheel.name.startswith(f"mares_ea-{version}-")


@pytest.mark.skipif(not SDIST, reason="set MARES_EA_SDIST to a built sdist")
def test_sdist_builds_from_source_and_runs(tmp_path: Path):
    sdist = Path(SDIST or "").resolve()
    assert sdist.is_file(), f"MARES_EA_SDIST={SDIST} is not a file"
    # A target directory of its own: the repository's would count its artefacts as fresh for
    # the sdist's (older) sources and compile nothing. The dev profile only saves LTO time.
    env = {
        **os.environ,
        "MATURIN_PEP517_ARGS": "--profile dev",
        "CARGO_TARGET_DIR": str(tmp_path / "target"),
    }
    # --no-cache-dir: a wheel pip built from this sdist before would be reused.
    version = install_and_smoke(sdist, tmp_path / "venv", env, "--no-cache-dir")
    assert sdist.name == f"mares_ea-{version}.tar.gz"
