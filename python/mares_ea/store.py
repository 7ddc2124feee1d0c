"""Sweeps streamed to a Parquet dataset, for results larger than memory.

``monte_carlo(..., store="sweep.parquet")`` writes the dataset and returns a
:class:`StoredSweep`; :meth:`SweepResult.open <mares_ea.SweepResult.open>` opens one again.

Layout of the dataset (a directory):

``part-<start>-<stop>.parquet``
    One file per chunk with the samples ``start <= i < stop`` (both 19 digits, zero-padded,
    so that the names sort in sample order). Columns: ``sample`` (int64, the sample index),
    the parameter columns, the metric columns of :attr:`SweepResult.metrics
    <mares_ea.SweepResult.metrics>` and ``eigenvalue_re_<k>`` / ``eigenvalue_im_<k>``
    (``k = 1..n``), all float64; the schema's metadata ``mares_ea_run`` names the run that
    wrote it. A chunk's file is written by whoever computes the chunk (a Dask worker, on the
    Dask backend: the directory must then be on a file system all workers share), first
    under a hidden temporary name and then renamed, so a reader never sees half a file. A
    chunk whose run is no longer the side file's (a task of a failed or interrupted Dask
    sweep that finished after a new sweep replaced it) is discarded: it reads the side file
    just before its rename. One that lands all the same (in that instant, or where a network
    file system shows a stale side file) is removed when the new sweep finishes if its name
    is not the new sweep's; if it is, the new sweep finds another run's file and leaves the
    store incomplete, and a reader refuses it. One that lands after the new sweep finished
    (only through such a stale cache) stays: :class:`StoredSweep` reads only the sweep's own
    files, but a reader of the whole directory (pandas, Dask) would see its rows; its
    schema's ``mares_ea_run`` tells them apart.
``_mares_ea_sweep.json``
    ``format = "mares-ea-sweep-parquet"``, ``version``, ``complete`` (false while the sweep
    runs, so an interrupted sweep is recognised), ``run`` (a random name of the sweep that
    wrote it), ``n_samples``, ``chunk_size``, the column names and ``info``
    (:attr:`SweepResult.info <mares_ea.SweepResult.info>`; a non-finite number in it is
    the string ``"inf"``, ``"-inf"`` or ``"nan"``, so that the file is strict JSON). Its leading
    underscore makes pyarrow, pandas, polars and Dask skip it when they read the directory.

Memory: writing holds one chunk per worker; reading a column holds that column;
:meth:`StoredSweep.summary` holds the per-sample class masks (4 bytes per sample) and the
selected values of one column at a time (8 bytes per sample, about twice that while its
quantiles are sorted).
"""

from __future__ import annotations

import json
import math
import os
import re
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._core import SweepError
from .montecarlo import (
    _FLAGS,
    MAX_CHUNKS,
    MAX_TABLE_BYTES,
    SweepResult,
    SweepSummary,
    _Masks,
    _reference_changes,
    _summarize,
    _table_columns,
    worse,
)

__all__ = ["STORE_FORMAT", "STORE_VERSION", "StoredSweep"]

STORE_FORMAT = "mares-ea-sweep-parquet"
"""Format name in a stored sweep's side file."""
STORE_VERSION = 1
"""Format version in a stored sweep's side file; :meth:`SweepResult.open` reads only it."""
MANIFEST = "_mares_ea_sweep.json"
"""The dataset's side file (format, version, completeness, the sweep's info)."""
_PART = re.compile(r"part-(\d{19})-(\d{19})\.parquet")
RUN_KEY = b"mares_ea_run"
"""A chunk file's schema metadata key naming the run that wrote it."""
# Temporary files: a chunk's (a uuid or, before, a process id) and the side file's.
_TEMPORARY = re.compile(r"\.(part-\d{19}-\d{19}\.parquet|_mares_ea_sweep\.json)(\.[0-9a-f]+)?\.tmp")


def _pyarrow() -> Any:
    """``pyarrow.parquet``, or a SweepError saying which extra installs it."""
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise SweepError(
            "a sweep store is a Parquet dataset and needs pyarrow: pip install 'mares-ea[store]'"
        ) from None
    return pq


def _part_name(start: int, stop: int) -> str:
    return f"part-{start:019d}-{stop:019d}.parquet"


def _eigenvalue_columns(n: int) -> list[str]:
    return [f"eigenvalue_{part}_{k}" for k in range(1, n + 1) for part in ("re", "im")]


def _write_chunk(
    directory: str | Path, plan: Any, start: int, table: NDArray[np.float64], run: str
) -> bool:
    """Write the core's rows ``table`` of samples ``start, start + 1, ...`` of sweep ``run``
    to their file in ``directory`` (atomically: a temporary file renamed). False, and nothing
    written, if the directory's side file is no longer ``run``'s."""
    pq = _pyarrow()
    import pyarrow as pa

    n_eig = plan.n_eigenvalues
    metrics, _ = _table_columns(table, plan)
    columns: dict[str, Any] = {"sample": np.arange(start, start + table.shape[0], dtype=np.int64)}
    columns.update({name: table[:, k] for k, name in enumerate(plan.parameter_names)})
    columns.update(metrics)
    # The core's raw real and imaginary parts, so reading rebuilds the same complex values.
    e0 = table.shape[1] - 2 * n_eig
    columns.update({name: table[:, e0 + k] for k, name in enumerate(_eigenvalue_columns(n_eig))})
    name = _part_name(start, start + table.shape[0])
    final = Path(directory) / name
    # A name of its own: a task of a replaced sweep may write the same chunk at the same time,
    # from a thread of the same process or a process of the same number on another host.
    temporary = final.with_name(f".{name}.{uuid.uuid4().hex}.tmp")
    try:
        schema_metadata = {RUN_KEY: run.encode()}
        pq.write_table(pa.table(columns, metadata=schema_metadata), temporary, compression="zstd")
        current = _read_manifest(Path(directory))
        if current is None or current.get("run") != run:
            temporary.unlink()
            return False
        os.replace(temporary, final)
    except BaseException:
        # An interrupt or a failed write leaves no temporary file behind.
        temporary.unlink(missing_ok=True)
        raise
    return True


def _holds_samples(pf: Any, start: int, stop: int) -> bool:
    """Whether a chunk file's ``sample`` column is ``start, ..., stop - 1``: an int64 column
    without nulls whose row groups' statistics are consecutive ranges, in order (their
    values are not read, so an order changed within a row group goes unseen), or, for a file
    whose writer recorded no statistics, the column itself."""
    import pyarrow as pa

    schema = pf.schema_arrow
    j = schema.get_field_index("sample")
    if j < 0 or schema.field(j).type != pa.int64() or pf.metadata.num_rows != stop - start:
        return False
    at = start
    for g in range(pf.num_row_groups):
        group = pf.metadata.row_group(g)
        st = group.column(j).statistics
        if st is None or not st.has_min_max or not st.has_null_count:
            sample = pf.read(columns=["sample"]).column(0)
            return sample.null_count == 0 and np.array_equal(sample, np.arange(start, stop))
        if st.null_count != 0 or (st.min, st.max) != (at, at + group.num_rows - 1):
            return False
        at += group.num_rows
    return at == stop


def _read_manifest(path: Path) -> dict[str, Any] | None:
    """The side file's contents, or None if ``path`` has none."""
    try:
        text = (path / MANIFEST).read_text()
    except FileNotFoundError:
        return None
    except (IsADirectoryError, UnicodeDecodeError):
        # Not a file of ours; any other OSError (permissions, I/O) is the file system's.
        text = ""
    try:
        manifest = json.loads(text, object_hook=_finite_back)
    except ValueError:
        manifest = None
    if not isinstance(manifest, dict) or manifest.get("format") != STORE_FORMAT:
        raise SweepError(f"{path / MANIFEST} is not the side file of a mares-ea sweep dataset")
    return manifest


def _strict(value: Any) -> Any:
    """``value`` with every non-finite float as the string ``"inf"``, ``"-inf"`` or ``"nan"``
    (JSON has no such numbers; Python's ``Infinity`` is rejected by strict parsers)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    return value


def _finite_back(obj: dict[str, Any]) -> dict[str, Any]:
    """The distributions of a side file's ``info`` with their non-finite bounds as floats
    again (the inverse of :func:`_strict` where numbers are expected)."""
    dists = obj.get("distributions")
    if isinstance(dists, dict):
        obj["distributions"] = {
            name: [
                float(v) if isinstance(v, str) and v in ("inf", "-inf", "nan") else v for v in spec
            ]
            if isinstance(spec, list)
            else spec
            for name, spec in dists.items()
        }
    return obj


def _write_manifest(directory: Path, manifest: dict[str, Any]) -> None:
    # A name of its own: two sweeps may write the side file at once (one finishing, one
    # replacing it).
    temporary = directory / f".{MANIFEST}.{uuid.uuid4().hex}.tmp"
    temporary.write_text(json.dumps(_strict(manifest), allow_nan=False))
    os.replace(temporary, directory / MANIFEST)


def _prepare(path: str | Path, overwrite: bool) -> Path:
    """The store directory, created or emptied; never deletes anything but a dataset of
    ours. Absolute, because Dask workers resolve a relative path against their own working
    directory."""
    directory = Path(path).absolute()
    if directory.exists() and not directory.is_dir():
        raise SweepError(f"store {directory} is a file; give a new or empty directory")
    if not directory.exists():
        directory.mkdir(parents=True)
        return directory
    entries = list(directory.iterdir())
    if not entries:
        return directory
    if _read_manifest(directory) is None:
        raise SweepError(
            f"store {directory} is a directory with other files in it, not a mares-ea sweep "
            "dataset; give a new or empty directory"
        )
    if not overwrite:
        raise SweepError(
            f"store {directory} already holds a sweep dataset; pass overwrite=True to replace "
            "it, or give another directory"
        )
    foreign = [
        e.name
        for e in entries
        if e.name != MANIFEST and not any(p.fullmatch(e.name) for p in (_PART, _TEMPORARY))
    ]
    if foreign:
        raise SweepError(
            f"store {directory} holds a sweep dataset and other files ({', '.join(foreign[:3])}); "
            "not overwriting: move them or give another directory"
        )
    # The side file last, so an interrupted overwrite still looks like one of ours.
    # A task of a failed sweep may still rename its file away meanwhile (missing_ok).
    for e in entries:
        if e.name != MANIFEST:
            e.unlink(missing_ok=True)
    (directory / MANIFEST).unlink()
    return directory


class _Writer:
    """The store of one sweep: prepares the directory and records the sweep as incomplete,
    then complete after every chunk's file is in place (:meth:`finish`)."""

    def __init__(
        self,
        path: str | Path,
        overwrite: bool,
        plan: Any,
        info: dict[str, Any],
        n_samples: int,
        chunk_size: int,
    ) -> None:
        _pyarrow()
        self.directory = _prepare(path, bool(overwrite))
        metrics, _ = _table_columns(np.zeros((0, len(plan.columns))), plan)
        self.run = uuid.uuid4().hex
        self.manifest = {
            "format": STORE_FORMAT,
            "version": STORE_VERSION,
            "complete": False,
            "run": self.run,
            "n_samples": n_samples,
            "chunk_size": chunk_size,
            "parameter_names": list(plan.parameter_names),
            "metric_names": list(metrics),
            "n_eigenvalues": plan.n_eigenvalues,
            "info": info,
        }
        _write_manifest(self.directory, self.manifest)

    def finish(self) -> StoredSweep:
        """Record the sweep as complete, once every chunk's file is there and this sweep's,
        after removing any chunk file that is not one of its own (one a task of a replaced
        sweep renamed in the instant before the side file changed; :func:`_write_chunk`).
        A SweepError, touching nothing, if another sweep replaced the store meanwhile."""
        current = _read_manifest(self.directory)
        if current is None or current.get("run") != self.run:
            raise SweepError(
                f"store {self.directory} was replaced by another sweep while this one ran; "
                "its results are not in it"
            )
        pq = _pyarrow()
        n, chunk = self.manifest["n_samples"], self.manifest["chunk_size"]
        own = [_part_name(s, min(s + chunk, n)) for s in range(0, n, chunk)]
        wanted = set(own)
        for entry in self.directory.iterdir():
            if _PART.fullmatch(entry.name) and entry.name not in wanted:
                entry.unlink()
        import pyarrow as pa

        for name in own:
            file = self.directory / name
            try:
                run = (pq.read_schema(file).metadata or {}).get(RUN_KEY)
            except (pa.ArrowException, OSError):
                run = None
            if run != self.run.encode():
                raise SweepError(
                    f"{file} is missing, damaged or another sweep's; the store is left "
                    "incomplete: run the sweep again with overwrite=True"
                )
        self.manifest["complete"] = True
        _write_manifest(self.directory, self.manifest)
        return StoredSweep(self.directory)


class _LazyColumns(Mapping[str, NDArray[np.float64]]):
    """Metric columns read from the dataset when asked for."""

    def __init__(self, sweep: StoredSweep) -> None:
        self._sweep = sweep

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        if name not in self._sweep.metric_names:
            raise KeyError(name)
        return self._sweep.column(name)

    def __contains__(self, name: object) -> bool:
        # Mapping's default reads the column to find out.
        return name in self._sweep.metric_names

    def __iter__(self) -> Iterator[str]:
        return iter(self._sweep.metric_names)

    def __len__(self) -> int:
        return len(self._sweep.metric_names)


class StoredSweep:
    """A sweep in a Parquet dataset (see the module docs), read a column at a time.

    It has :class:`~mares_ea.SweepResult`'s per-sample models, ``plant(i)``, ``vehicle(i)``
    and ``operating_point(i)`` (as :meth:`SweepResult.plant <mares_ea.SweepResult.plant>`
    and the others, read from the sample's chunk), its :meth:`summary` and :meth:`to_pandas`;
    :meth:`to_result` gives the whole sweep in memory as a ``SweepResult`` when it fits.

    Parameters
    ----------
    path : str or Path
        The dataset's directory, as given to ``monte_carlo(..., store=path)``.

    Attributes
    ----------
    path : Path
    n_samples : int
    parameter_names : tuple of str
    metric_names : tuple of str
        The metric columns, named and ordered as :attr:`SweepResult.metrics
        <mares_ea.SweepResult.metrics>`.
    metrics : mapping of str -> (n_samples,) ndarray
        The metric columns, each read from the files when it is looked up.
    info : dict
        :attr:`SweepResult.info <mares_ea.SweepResult.info>` of the sweep.
    files : list of Path
        The chunks' files in sample order.

    Raises
    ------
    SweepError
        ``path`` is no mares-ea sweep dataset, one of another format version, one whose
        sweep did not finish (interrupted: run it again with ``overwrite=True``), or one
        that lacks a chunk's file.

    Examples
    --------
    pandas, polars and Dask read the directory directly (they skip the side file):
    ``pandas.read_parquet(path)``, ``polars.scan_parquet(f"{path}/*.parquet")``,
    ``dask.dataframe.read_parquet(path)``.

    >>> import tempfile, pandas as pd, dask.dataframe as dd
    >>> from mares_ea import SweepResult, mares, monte_carlo
    >>> path = tempfile.mkdtemp() + "/sweep.parquet"
    >>> sweep = monte_carlo(mares.paper_design(), mares.uncertainty(0.2), n_samples=3000,
    ...                     seed=1, chunk_size=1000, store=path)
    >>> [f.name for f in SweepResult.open(path).files][:2]
    ['part-0000000000000000000-0000000000000001000.parquet', \
'part-0000000000000001000-0000000000000002000.parquet']
    >>> SweepResult.open(path).summary().n_samples
    3000
    >>> df = pd.read_parquet(path, columns=["sample", "m33", "spectral_abscissa"])
    >>> len(df), bool((df["spectral_abscissa"] == sweep.column("spectral_abscissa")).all())
    (3000, True)
    >>> int(dd.read_parquet(path, columns=["stable"])["stable"].sum().compute()) \
== int(sweep.column("stable").sum())
    True
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise SweepError(f"{self.path} is not a directory, so no sweep dataset")
        manifest = _read_manifest(self.path)
        if manifest is None:
            raise SweepError(f"{self.path} is not a mares-ea sweep dataset (it has no {MANIFEST})")
        if manifest.get("version") != STORE_VERSION:
            raise SweepError(
                f"{self.path} is a sweep dataset of format version {manifest.get('version')}; "
                f"this mares-ea reads version {STORE_VERSION}"
            )
        if manifest.get("complete") is not True:
            raise SweepError(
                f"{self.path}: the sweep writing it did not finish (interrupted, or still "
                "running); run it again with overwrite=True"
            )
        try:
            self.n_samples = int(manifest["n_samples"])
            chunk = int(manifest["chunk_size"])
            self.parameter_names = tuple(str(n) for n in manifest["parameter_names"])
            self.metric_names = tuple(str(n) for n in manifest["metric_names"])
            self.n_eigenvalues = int(manifest["n_eigenvalues"])
            self.info: dict[str, Any] = dict(manifest["info"])
        except (KeyError, TypeError, ValueError) as exc:
            raise SweepError(f"{self.path / MANIFEST} lacks or mistypes {exc}") from None
        missing = (_FLAGS | {"spectral_abscissa", "min_damping"}) - set(self.metric_names)
        described = self.n_samples >= 1 and chunk >= 1 and self.n_eigenvalues >= 0
        if (
            missing
            or not described
            or -(-self.n_samples // chunk) > MAX_CHUNKS
            or "model" not in self.info
        ):
            raise SweepError(f"{self.path / MANIFEST} does not describe a sweep's columns")
        run = manifest.get("run")
        # Stores written before runs were named have none to check.
        self._run = None if run is None else str(run).encode()
        self._ranges = [
            (s, min(s + chunk, self.n_samples)) for s in range(0, self.n_samples, chunk)
        ]
        self.files = [self.path / _part_name(s, e) for s, e in self._ranges]
        absent = [f.name for f in self.files if not f.is_file()]
        if absent:
            raise SweepError(
                f"{self.path} lacks {len(absent)} of its {len(self.files)} chunk files "
                f"({absent[0]}, ...); run the sweep again with overwrite=True"
            )
        self.metrics: Mapping[str, NDArray[np.float64]] = _LazyColumns(self)
        self._last_parameters: tuple[int, NDArray[np.float64]] = (-1, np.empty((0, 0)))

    # The per-sample models are SweepResult's, over this sweep's rows (_parameters_of).
    _row = SweepResult._row
    plant = SweepResult.plant
    vehicle = SweepResult.vehicle
    operating_point = SweepResult.operating_point

    def __repr__(self) -> str:
        return f"StoredSweep({str(self.path)!r}, n_samples={self.n_samples})"

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column of the files, in their order."""
        eigenvalues = _eigenvalue_columns(self.n_eigenvalues)
        return ("sample", *self.parameter_names, *self.metric_names, *eigenvalues)

    def chunks(self, columns: list[str]) -> Iterator[tuple[int, Any]]:
        """``(start, pyarrow.Table)`` of each chunk's file in sample order, with ``columns``."""
        unknown = [c for c in columns if c not in self.columns]
        if unknown:
            raise KeyError(
                f"unknown column(s) {unknown}; the columns are {', '.join(self.columns)}"
            )
        for k in range(len(self.files)):
            yield self._ranges[k][0], self._chunk(k, columns)

    def _chunk(self, k: int, columns: list[str]) -> Any:
        """Chunk ``k``'s file with ``columns``, checked to be this sweep's: its rows are the
        chunk's samples (:func:`_holds_samples`, by the ``sample`` column's statistics, so
        the column itself is not read), its run and its columns' types are this sweep's."""
        pq = _pyarrow()
        import pyarrow as pa

        (start, stop), file = self._ranges[k], self.files[k]
        again = "; run the sweep again with overwrite=True"
        try:
            pf = pq.ParquetFile(file)
            schema = pf.schema_arrow
            absent = [c for c in columns if schema.get_field_index(c) < 0]
            if absent:
                raise SweepError(f"{file} lacks the column {absent[0]}{again}")
            mistyped = [
                c for c in columns if c != "sample" and schema.field(c).type != pa.float64()
            ]
            if mistyped:
                raise SweepError(f"{file}: column {mistyped[0]} is not float64{again}")
            if self._run is not None and (schema.metadata or {}).get(RUN_KEY) != self._run:
                raise SweepError(f"{file} was written by another sweep than this one{again}")
            if not _holds_samples(pf, start, stop):
                raise SweepError(f"{file} does not hold the samples {start} to {stop - 1}{again}")
            return pf.read(columns=columns)
        except (pa.ArrowException, OSError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise SweepError(
                f"{file} cannot be read as a chunk of this sweep ({first}){again}"
            ) from None

    def _parameters_of(self, i: int) -> NDArray[np.float64]:
        """Sample ``i``'s parameters, read from its chunk (the last chunk read is kept, so
        that the samples of one chunk cost one read)."""
        # Every chunk but the last has the first one's size.
        k, chunk = divmod(i, self._ranges[0][1])
        if self._last_parameters[0] != k:
            table = self._chunk(k, list(self.parameter_names))
            rows = np.empty((table.num_rows, len(self.parameter_names)))
            for c, n in enumerate(self.parameter_names):
                rows[:, c] = table.column(n).to_numpy()
            self._last_parameters = (k, rows)
        return self._last_parameters[1][chunk].copy()

    def column(self, name: str, where: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """Column ``name`` over all samples, or over those where the boolean mask ``where``
        (``n_samples`` long) is true; read chunk by chunk, so only the selected values are
        kept."""
        if where is not None:
            where = np.asarray(where)
            # An integer array would index, not select: numpy takes 0/1 as sample numbers.
            if where.shape != (self.n_samples,) or where.dtype != np.bool_:
                raise SweepError(
                    f"where must be a boolean mask of n_samples = {self.n_samples} entries, "
                    f"got {where.dtype} of shape {where.shape}"
                )
        parts = []
        for start, table in self.chunks([name]):
            values = table.column(0).to_numpy()
            parts.append(values if where is None else values[where[start : start + len(values)]])
        return np.concatenate(parts)

    @property
    def parameters(self) -> NDArray[np.float64]:
        """``(n_samples, p)`` sampled parameters, columns ``parameter_names``."""
        if not self.parameter_names:
            return np.empty((self.n_samples, 0))
        return np.column_stack([self.column(n) for n in self.parameter_names])

    @property
    def eigenvalues(self) -> NDArray[np.complex128]:
        """``(n_samples, n)`` closed-loop eigenvalues."""
        names = _eigenvalue_columns(self.n_eigenvalues)
        re = np.column_stack([self.column(n) for n in names[0::2]])
        im = np.column_stack([self.column(n) for n in names[1::2]])
        return re + 1j * im

    def summary(self) -> SweepSummary:
        """:meth:`SweepResult.summary <mares_ea.SweepResult.summary>` by streaming over the
        chunks, with the same numbers.

        The counts and probabilities are sums over the chunks. The quantiles are exact, not a
        streaming approximation: each metric's selected values (those of the usable samples)
        are read one column at a time and sorted, so the largest column must fit in memory
        (8 bytes per sample; 100 million samples: 0.8 GB, about twice that while sorting).
        """
        flags = ["valid", "design_ok", "stable", "diverged"]
        parts = [_Masks.of(*(t.column(f).to_numpy() for f in flags)) for _, t in self.chunks(flags)]
        masks = _Masks(
            *(
                np.concatenate([getattr(m, f) for m in parts])
                for f in ("physical", "designed", "stable", "usable")
            )
        )
        return _summarize(
            masks,
            self.metric_names,
            self.column,
            lambda name: _reference_changes(self.info, self.metrics, name),
        )

    def to_result(self) -> SweepResult:
        """The whole sweep in memory, as :func:`~mares_ea.monte_carlo` without ``store``
        returns it (bit for bit); a SweepError if it is larger than the in-memory limit."""
        width = len(self.columns)
        if self.n_samples * width * 8 > MAX_TABLE_BYTES:
            raise SweepError(
                f"{self.n_samples} samples of {width} columns exceed the in-memory limit of "
                f"{MAX_TABLE_BYTES / 2**30:.0f} GiB; read columns with .column(name) or "
                "the dataset with pandas/polars/Dask"
            )
        metrics = {name: self.column(name) for name in self.metric_names}
        return SweepResult(
            self.parameters, self.parameter_names, metrics, self.eigenvalues, dict(self.info)
        )

    def to_pandas(self, columns: list[str] | None = None) -> Any:
        """A DataFrame indexed by ``sample`` with ``columns`` (default: parameters and
        metrics, as :meth:`SweepResult.to_pandas <mares_ea.SweepResult.to_pandas>`)."""
        from ._optional import pandas

        pd = pandas("StoredSweep.to_pandas")
        wanted = [*self.parameter_names, *self.metric_names] if columns is None else columns
        wanted = [c for c in wanted if c != "sample"]
        frames = [t.to_pandas() for _, t in self.chunks(["sample", *wanted])]
        df = pd.concat(frames, ignore_index=True).set_index("sample")
        metrics = [n for n in wanted if n in self.metric_names and n not in _FLAGS]
        df.attrs["worse"] = {n: worse(n) for n in metrics}
        return df
