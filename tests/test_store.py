"""Tests of mares_ea.store: sweeps streamed to a Parquet dataset and read back lazily."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from mares_ea import Normal, SweepError, SweepResult, Uncertainty, mares, monte_carlo
from mares_ea import montecarlo as mc
from mares_ea.cli import main
from mares_ea.store import MANIFEST, STORE_VERSION, StoredSweep

pytest.importorskip("pyarrow")


@pytest.fixture(scope="module")
def design():
    return mares.paper_design()


def same(a: SweepResult, b: SweepResult) -> bool:
    return (
        a.parameter_names == b.parameter_names
        and np.array_equal(a.parameters, b.parameters)
        and np.array_equal(a.eigenvalues, b.eigenvalues, equal_nan=True)
        and list(a.metrics) == list(b.metrics)
        and all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=True) for k in a.metrics)
    )


def wide() -> Uncertainty:
    """Wide enough that some samples are non-physical and some unstable, so the summary's
    classes all have members."""
    return Uncertainty(
        {
            "m33": Normal(61.0, 40.0),
            "M_q": Normal(-12.0, 30.0),
            "Z_theta": Normal(0.0, 100.0),
            "u0": 1.0,
            "l_v": 1.0,
        }
    )


@pytest.mark.parametrize(
    ("mode", "scenario", "workers", "chunk_size"),
    [("fixed", "depth_step", 1, 250), ("fixed", "slope", 2, 1000), ("redesign", None, 2, 77)],
)
def test_stored_rows_equal_the_in_memory_sweep(
    tmp_path, design, mode, scenario, workers, chunk_size
):
    kw = dict(scenario=scenario, n_samples=600, seed=5, mode=mode)
    memory = monte_carlo(design, wide(), **kw)
    stored = monte_carlo(
        design, wide(), workers=workers, chunk_size=chunk_size, store=tmp_path / "s", **kw
    )
    assert isinstance(stored, StoredSweep)
    assert len(stored.files) == -(-600 // chunk_size)
    assert same(stored.to_result(), memory)
    assert stored.to_result().info == memory.info
    reopened = SweepResult.open(tmp_path / "s")
    assert list(reopened.metrics) == list(memory.metrics)
    assert np.array_equal(
        reopened.metrics["spectral_abscissa"], memory.metrics["spectral_abscissa"], equal_nan=True
    )


@pytest.mark.parametrize("scenario", [None, "depth_step"])
def test_streamed_summary_equals_the_in_memory_summary(tmp_path, design, scenario):
    kw = dict(scenario=scenario, n_samples=900, seed=8)
    memory = monte_carlo(design, wide(), **kw).summary()
    stored = monte_carlo(design, wide(), chunk_size=128, store=tmp_path / "s", **kw).summary()
    assert memory.n_invalid > 0 and memory.n_unstable > 0 and memory.n_usable > 0
    assert memory.n_diverged > 0 or scenario is None
    assert stored == memory
    assert str(stored) == str(memory)


def test_dask_workers_write_the_same_rows(tmp_path, design):
    pytest.importorskip("dask.distributed")
    from dask.distributed import Client, LocalCluster

    kw = dict(scenario="depth_step", n_samples=300, seed=21)
    memory = monte_carlo(design, wide(), **kw)
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster,
        Client(cluster) as client,
    ):
        stored = monte_carlo(
            design,
            wide(),
            backend="dask",
            client=client,
            chunk_size=70,
            store=tmp_path / "s",
            **kw,
        )
    assert same(stored.to_result(), memory)
    assert stored.summary() == memory.summary()


def test_pandas_and_dask_read_the_dataset_directly(tmp_path, design):
    pd = pytest.importorskip("pandas")
    stored = monte_carlo(
        design, wide(), n_samples=500, seed=2, chunk_size=120, store=tmp_path / "s"
    )
    df = pd.read_parquet(tmp_path / "s").sort_values("sample")
    assert df["sample"].tolist() == list(range(500))
    assert np.array_equal(df["m33"].to_numpy(), stored.column("m33"))
    frame = stored.to_pandas()
    assert list(frame.columns) == [*stored.parameter_names, *stored.metric_names]
    assert frame.attrs["worse"]["min_damping"] == "lower"
    dd = pytest.importorskip("dask.dataframe")
    assert int(dd.read_parquet(tmp_path / "s")["valid"].sum().compute()) == int(
        stored.column("valid").sum()
    )


def test_the_store_lifts_the_in_memory_limit_but_bounds_a_chunk(tmp_path, design, monkeypatch):
    # The spectrum-only MARES table has over 30 columns (11 parameters, 14 for the
    # eigenvalues, the metrics): this limit refuses 2000 or 1500 rows, not 100.
    monkeypatch.setattr(mc, "MAX_TABLE_BYTES", 100 * 200 * 8)
    with pytest.raises(SweepError, match="store="):
        monte_carlo(design, wide(), n_samples=2000, seed=1)
    stored = monte_carlo(
        design, wide(), n_samples=2000, seed=1, chunk_size=100, store=tmp_path / "s"
    )
    assert stored.n_samples == 2000
    with pytest.raises(SweepError, match="chunk_size"):
        monte_carlo(design, wide(), n_samples=2000, seed=1, chunk_size=1500, store=tmp_path / "t")


def test_existing_paths_are_refused_unless_ours_and_overwrite(tmp_path, design):
    kw = dict(n_samples=300, seed=4)
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(SweepError, match="is a file"):
        monte_carlo(design, wide(), store=a_file, **kw)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(SweepError, match="other files"):
        monte_carlo(design, wide(), store=foreign, overwrite=True, **kw)
    assert (foreign / "notes.txt").read_text() == "keep me"

    with pytest.raises(SweepError, match="needs a store"):
        monte_carlo(design, wide(), overwrite=True, **kw)
    with pytest.raises(SweepError, match="directory path"):
        monte_carlo(design, wide(), store=3, **kw)
    ours = tmp_path / "ours"
    monte_carlo(design, wide(), store=ours, chunk_size=50, **kw)
    with pytest.raises(SweepError, match="overwrite=True"):
        monte_carlo(design, wide(), store=ours, **kw)
    # Replacing a 6-file dataset by a 2-file one leaves none of the old files behind.
    again = monte_carlo(design, wide(), store=ours, chunk_size=150, overwrite=True, n_samples=300,
                        seed=9)  # fmt: skip
    assert sorted(p.name for p in ours.iterdir()) == sorted(
        [MANIFEST, *(f.name for f in again.files)]
    )
    assert again.info["seed"] == 9
    (ours / "mine.csv").write_text("keep me")
    with pytest.raises(SweepError, match=r"mine\.csv"):
        monte_carlo(design, wide(), store=ours, overwrite=True, **kw)
    assert (ours / "mine.csv").exists() and len(SweepResult.open(ours).files) == 2


def test_open_refuses_what_is_not_a_complete_dataset_of_this_version(tmp_path, design):
    path = tmp_path / "s"
    monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    manifest = json.loads((path / MANIFEST).read_text())

    def opened_with(**changes):
        (path / MANIFEST).write_text(json.dumps(manifest | changes))
        return SweepResult.open(path)

    with pytest.raises(SweepError, match="version"):
        opened_with(version=STORE_VERSION + 1)
    with pytest.raises(SweepError, match="not the side file"):
        opened_with(format="something-else")
    with pytest.raises(SweepError, match="did not finish"):
        opened_with(complete=False)
    assert opened_with().n_samples == 300
    (path / "part-0000000000000000100-0000000000000000200.parquet").unlink()
    with pytest.raises(SweepError, match="lacks 1 of its 3"):
        SweepResult.open(path)
    with pytest.raises(SweepError, match=r"no _mares_ea_sweep\.json"):
        SweepResult.open(tmp_path)


def test_without_pyarrow_the_error_names_the_extra(tmp_path, design, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(SweepError, match=r"mares-ea\[store\]"):
        monte_carlo(design, wide(), n_samples=10, seed=1, store=tmp_path / "s")
    assert not (tmp_path / "s").exists()
    with pytest.raises(SweepError, match=r"mares-ea\[store\]"):
        SweepResult.open(tmp_path)


def test_cli_sweep_store(tmp_path, design, capsys):
    path = tmp_path / "s"
    args = ["sweep", "--samples", "400", "--seed", "3", "--quiet", "--store", str(path)]
    assert main(args) == 0
    stored = SweepResult.open(path)
    memory = monte_carlo(design, mares.uncertainty(0.2), n_samples=400, seed=3)
    assert stored.summary() == memory.summary()
    assert str(memory.summary()) in capsys.readouterr().out
    assert main(args) == 1  # exists: needs --overwrite
    assert "overwrite" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    with pytest.raises(SystemExit):
        main([*args, "--out", str(tmp_path / "x.npz")])
