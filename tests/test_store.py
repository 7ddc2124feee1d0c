"""Tests of mares_ea.store: sweeps streamed to a Parquet dataset and read back lazily."""

from __future__ import annotations

import json
import math
import pickle
import shutil
import sys
import time

import numpy as np
import pytest

import mares_ea as ea
from mares_ea import (
    Normal,
    SweepError,
    SweepResult,
    TruncatedNormal,
    Uncertainty,
    mares,
    monte_carlo,
)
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


# wide() gives some samples modes too fast for RK4 at dt = 0.01 s, and the in-memory sweep
# says so; these tests compare rows, not warnings.
pytestmark = pytest.mark.filterwarnings("ignore:.*the integrator's, not the controller's")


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


def test_a_failed_dask_sweep_raises_its_error_and_leaves_no_chunk_in_the_next(tmp_path, design):
    pytest.importorskip("dask.distributed")
    import pyarrow.dataset as ds
    from dask.distributed import Client, LocalCluster

    def without_pyarrow():
        sys.modules["pyarrow"] = None
        sys.modules["pyarrow.parquet"] = None

    path = tmp_path / "s"
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=":0") as cluster,
        Client(cluster) as client,
    ):
        client.run(without_pyarrow, workers=[next(iter(client.scheduler_info()["workers"]))])
        # The worker's SweepError, unpickled on the client, is still a SweepError.
        with pytest.raises(SweepError, match=r"mares-ea\[store\]"):
            monte_carlo(
                design,
                wide(),
                scenario="depth_step",
                n_samples=2000,
                seed=21,
                backend="dask",
                client=client,
                chunk_size=100,
                store=path,
            )
        replaced = monte_carlo(
            design, wide(), n_samples=300, seed=4, chunk_size=150, store=path, overwrite=True
        )
        # Let the failed sweep's tasks still running end.
        while any(client.processing().values()):
            time.sleep(0.05)
    assert ds.dataset(path).count_rows() == 300
    assert _parts(path) == replaced.files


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


def test_a_column_selects_by_a_boolean_mask_only(tmp_path, design):
    stored = monte_carlo(design, wide(), n_samples=50, seed=2, chunk_size=20, store=tmp_path / "s")
    mask = np.arange(50) % 3 == 0
    values = stored.column("m33")
    assert np.array_equal(stored.column("m33", mask), values[mask])
    # 0/1 integers would index (samples 0 and 1 of each chunk), not select.
    for wrong in (mask.astype(int), mask.astype(float), mask[:-1]):
        with pytest.raises(SweepError, match="where must be a boolean mask of n_samples = 50"):
            stored.column("m33", wrong)


def test_a_local_store_computes_a_chunk_in_pieces(tmp_path, design, monkeypatch):
    # So that Ctrl-C and the progress bar wait for a piece (about a second), not a file.
    pieces = []
    real = mc._store_chunk

    def counted(spec, start, count, workers, store, plan=None, piece=None, done=None):
        def record(n):
            pieces.append(n)
            done(n)

        return real(spec, start, count, workers, store, plan, piece, record)

    monkeypatch.setattr(mc, "_store_chunk", counted)
    kw = dict(scenario="depth_step", n_samples=5000, seed=3, workers=1)
    stored = monte_carlo(design, wide(), chunk_size=2500, store=tmp_path / "s", **kw)
    assert pieces == [1024, 1024, 452] * 2
    assert same(stored.to_result(), monte_carlo(design, wide(), **kw))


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
    for damaged in ({"info": {}}, {"n_eigenvalues": -3}):
        with pytest.raises(SweepError, match="does not describe a sweep's columns"):
            opened_with(**damaged)
    assert opened_with().n_samples == 300
    (path / "part-0000000000000000100-0000000000000000200.parquet").unlink()
    with pytest.raises(SweepError, match="lacks 1 of its 3"):
        SweepResult.open(path)
    with pytest.raises(SweepError, match=r"no _mares_ea_sweep\.json"):
        SweepResult.open(tmp_path)


def _parts(path):
    return sorted(p for p in path.iterdir() if p.name.startswith("part-"))


def _rewrite(file, change, keep_run=True):
    """Rewrite a chunk file with ``change(table)``, keeping its schema metadata (its run)
    unless ``keep_run`` is false."""
    import pyarrow.parquet as pq

    table = pq.read_table(file)
    metadata = table.schema.metadata if keep_run else {}
    pq.write_table(change(table).replace_schema_metadata(metadata), file)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda f, other: shutil.copy(other, f), "does not hold the samples 100 to 199"),
        (lambda f, other: f.write_bytes(b"not parquet"), "cannot be read as a chunk"),
        (
            lambda f, other: _rewrite(f, lambda t: t.drop_columns(["spectral_abscissa"])),
            "lacks the column spectral_abscissa",
        ),
        (
            lambda f, other: _rewrite(
                f,
                lambda t: t.set_column(
                    t.schema.get_field_index("stable"),
                    "stable",
                    t.column("stable").cast("string"),
                ),
            ),
            "column stable is not float64",
        ),
        (
            lambda f, other: _rewrite(f, lambda t: t, keep_run=False),
            "written by another sweep",
        ),
    ],
    ids=[
        "another chunk's file",
        "not parquet",
        "a column missing",
        "a column of strings",
        "no run",
    ],
)
def test_a_damaged_chunk_is_a_sweep_error_naming_its_file(tmp_path, design, damage, message):
    path = tmp_path / "s"
    monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    first, second, _ = _parts(path)
    damage(second, first)
    with pytest.raises(SweepError, match=f"{second.name}.*{message}.*overwrite=True"):
        SweepResult.open(path).summary()


def test_a_damaged_side_file_is_a_sweep_error(tmp_path, design):
    path = tmp_path / "s"
    monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    (path / MANIFEST).write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SweepError, match="not the side file"):
        SweepResult.open(path)
    (path / MANIFEST).unlink()
    (path / MANIFEST).mkdir()
    with pytest.raises(SweepError, match="not the side file"):
        SweepResult.open(path)


def test_a_chunk_of_a_replaced_sweep_is_discarded(tmp_path, design, monkeypatch):
    # A Dask task of a failed sweep can finish after a new sweep replaced the store: its
    # file must not land among the new sweep's, and the old sweep must not go on as if it
    # had written it. Here the first chunk writes as such a task.
    path = tmp_path / "s"
    real = mc._store_chunk

    def stale(spec, start, count, workers, store, *rest):
        return real(spec, start, count, workers, (store[0], "a replaced sweep"), *rest)

    monkeypatch.setattr(mc, "_store_chunk", stale)
    with pytest.raises(SweepError, match="replaced by another sweep while this one ran"):
        monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    assert [p.name for p in path.iterdir()] == [MANIFEST]
    assert json.loads((path / MANIFEST).read_text())["complete"] is False


def _before_finishing(monkeypatch, act):
    """Run ``act(directory)`` after a store sweep's chunks are written, before it finishes."""
    real = mc._run_chunks

    def then_act(spec, plan, chunks, table, backend, client, workers, progress, store, *rest):
        real(spec, plan, chunks, table, backend, client, workers, progress, store, *rest)
        act(store[0])

    monkeypatch.setattr(mc, "_run_chunks", then_act)


def test_a_sweep_whose_store_was_replaced_does_not_finish(tmp_path, design, monkeypatch):
    path = tmp_path / "s"

    def replace(directory):
        manifest = json.loads((directory / MANIFEST).read_text())
        (directory / MANIFEST).write_text(json.dumps(manifest | {"run": "another sweep"}))

    _before_finishing(monkeypatch, replace)
    with pytest.raises(SweepError, match="replaced by another sweep"):
        monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    manifest = json.loads((path / MANIFEST).read_text())
    assert manifest["run"] == "another sweep" and manifest["complete"] is False
    assert len(_parts(path)) == 3  # left to the sweep that replaced it


def test_a_chunk_of_another_run_under_the_sweeps_name_leaves_it_incomplete(
    tmp_path, design, monkeypatch
):
    path = tmp_path / "s"
    _before_finishing(monkeypatch, lambda d: _rewrite(_parts(d)[1], lambda t: t, keep_run=False))
    with pytest.raises(SweepError, match="another sweep's; the store is left incomplete"):
        monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    assert json.loads((path / MANIFEST).read_text())["complete"] is False


@pytest.mark.parametrize(
    "damage",
    [
        lambda f: _rewrite(f, lambda t: t, keep_run=False),
        lambda f: f.write_bytes(b"not parquet"),
        lambda f: f.write_bytes(b""),
    ],
    ids=["no metadata", "not parquet", "empty"],
)
def test_finishing_refuses_a_damaged_chunk_with_a_sweep_error(
    tmp_path, design, monkeypatch, damage
):
    path = tmp_path / "s"
    _before_finishing(monkeypatch, lambda d: damage(_parts(d)[1]))
    with pytest.raises(SweepError, match="missing, damaged or another sweep's"):
        monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)


def test_chunks_are_read_whatever_their_row_groups_and_statistics(tmp_path, design):
    import pyarrow.parquet as pq

    path = tmp_path / "s"
    sweep = monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    expected = sweep.column("spectral_abscissa")
    for options in ({"row_group_size": 30}, {"write_statistics": False}):
        for file in _parts(path):
            table = pq.read_table(file)
            pq.write_table(table, file, **options)
        column = SweepResult.open(path).column("spectral_abscissa")
        assert np.array_equal(column, expected, equal_nan=True)
    # Rows in another order: the statistics of several row groups (or the column) show it.
    for options in ({"row_group_size": 30}, {"write_statistics": False}):
        file = _parts(path)[1]
        table = pq.read_table(file)
        pq.write_table(table.take(np.arange(99, -1, -1)), file, **options)
        with pytest.raises(SweepError, match="does not hold the samples 100 to 199"):
            SweepResult.open(path).column("spectral_abscissa")
        pq.write_table(table, file)


def test_a_stored_sweep_over_given_plants_says_it_does_not_keep_them(tmp_path, design):
    base = design.plant.base
    plants = (np.repeat(base.A[None], 4, axis=0), np.repeat(base.B[None], 4, axis=0))
    stored = monte_carlo(design, plants=plants, store=tmp_path / "s")
    with pytest.raises(SweepError, match="does not keep them"):
        stored.plant(1)


def test_an_io_error_on_the_side_file_is_not_taken_for_another_dataset(
    tmp_path, design, monkeypatch
):
    import errno
    from pathlib import Path

    path = tmp_path / "s"
    monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    real = Path.read_text

    def failing(self, *args, **kwargs):
        if self.name == MANIFEST:
            raise OSError(errno.EIO, "Input/output error", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", failing)
    with pytest.raises(OSError, match="Input/output error") as info:
        SweepResult.open(path)
    assert not isinstance(info.value, SweepError)


def test_finishing_removes_chunk_files_that_are_not_the_sweeps(tmp_path, design, monkeypatch):
    # The file of a replaced sweep's task renamed in the instant before the side file changed.
    path = tmp_path / "s"
    stray = path / "part-0000000000000000000-0000000000000000150.parquet"
    real = mc._store_chunk

    def and_a_stray_file(spec, start, count, workers, store, *rest):
        stray.write_bytes(b"a chunk of another sweep's layout")
        return real(spec, start, count, workers, store, *rest)

    monkeypatch.setattr(mc, "_store_chunk", and_a_stray_file)
    sweep = monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    assert not stray.exists()
    assert _parts(path) == sweep.files


def test_a_stored_sweep_rebuilds_each_samples_models(tmp_path, design):
    from mares_ea import vehicles

    kw = dict(n_samples=250, seed=1)
    memory = monte_carlo(design, wide(), **kw)
    stored = monte_carlo(design, wide(), chunk_size=100, store=tmp_path / "s", **kw)
    for i in (0, 99, 100, 249, -1):
        a, b = stored.plant(i), memory.plant(i)
        assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B)
    with pytest.raises(IndexError):
        stored.plant(250)
    with pytest.raises(SweepError, match="integer"):
        stored.plant(True)
    truth = vehicles.mares()
    kw = dict(n_samples=20, seed=2, truth=truth)
    memory = monte_carlo(design, truth.uncertainty(0.2), **kw)
    stored = monte_carlo(design, truth.uncertainty(0.2), chunk_size=8, store=tmp_path / "t", **kw)
    for i in (0, 9, 19):
        assert stored.vehicle(i).parameters == memory.vehicle(i).parameters
        assert np.array_equal(stored.operating_point(i).state, memory.operating_point(i).state)


def test_the_side_file_is_strict_json_and_reads_back_infinite_bounds(tmp_path, design):
    unc = Uncertainty({"m33": TruncatedNormal(61.0, 5.0, -math.inf, 70.0)})
    path = tmp_path / "s"
    monte_carlo(design, unc, n_samples=50, seed=1, store=path)

    def refuse(constant):
        raise ValueError(constant)

    json.loads((path / MANIFEST).read_text(), parse_constant=refuse)
    memory = monte_carlo(design, unc, n_samples=50, seed=1)
    assert SweepResult.open(path).info == memory.info


def test_errors_pickle_as_their_own_class():
    # Dask returns a worker's exception to the client as a pickle.
    for cls in (ea.MaresEaError, ea.SweepError, ea.EigenstructureError, ea.SimulationError):
        error = pickle.loads(pickle.dumps(cls("message")))
        assert type(error) is cls and str(error) == "message"


def test_a_misconfigured_backend_leaves_an_existing_store_alone(tmp_path, design):
    path = tmp_path / "s"
    monte_carlo(design, wide(), n_samples=300, seed=4, chunk_size=100, store=path)
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    kw = dict(n_samples=300, seed=4, store=path, overwrite=True)
    with pytest.raises(SweepError, match=r"dask\.distributed\.Client"):
        monte_carlo(design, wide(), backend="dask", client="tcp://scheduler:8786", **kw)
    with pytest.raises(SweepError, match="backend='dask' only"):
        monte_carlo(design, wide(), client=object(), **kw)
    with pytest.raises(SweepError, match="chunks"):
        monte_carlo(design, wide(), **(kw | {"n_samples": 2**62}))
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before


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
    # The option's name, not the API's overwrite=True.
    assert "pass --overwrite to replace it" in capsys.readouterr().err
    # ... and a path that names an argument is left as it is.
    odd = tmp_path / "n_samples_and_overwrite=True" / "s"
    odd_args = ["sweep", "--samples", "40", "--quiet", "--store", str(odd)]
    assert main(odd_args) == 0 and main(odd_args) == 1
    assert f"store {odd} already holds" in capsys.readouterr().err
    assert main([*args, "--overwrite"]) == 0
    with pytest.raises(SystemExit):
        main([*args, "--out", str(tmp_path / "x.npz")])
