"""Sweeps streamed to a Parquet dataset, for results larger than memory.

``monte_carlo(..., store="sweep.parquet")`` writes the dataset and returns a
:class:`StoredSweep`; :meth:`SweepResult.open <mares_ea.SweepResult.open>` opens one again.

Layout of the dataset (a directory):

``part-<start>-<stop>.parquet``
    One file per chunk with the samples ``start <= i < stop`` (both 19 digits, zero-padded,
    so that the names sort in sample order). Columns: ``sample`` (int64, the sample index),
    the parameter columns, the metric columns of :attr:`SweepResult.metrics
    <mares_ea.SweepResult.metrics>` and ``eigenvalue_re_<k>`` / ``eigenvalue_im_<k>``
    (``k = 1..n``), all float64. A chunk's file is written by whoever computes the chunk (a
    Dask worker, on the Dask backend: the directory must then be on a file system all
    workers share), first under a hidden temporary name and then renamed, so a reader never
    sees half a file.
``_mares_ea_sweep.json``
    ``format = "mares-ea-sweep-parquet"``, ``version``, ``complete`` (false while the sweep
    runs, so an interrupted sweep is recognised), ``n_samples``, ``chunk_size``, the column
    names and ``info`` (:attr:`SweepResult.info <mares_ea.SweepResult.info>`). Its leading
    underscore makes pyarrow, pandas, polars and Dask skip it when they read the directory.

Memory: writing holds one chunk per worker; reading a column holds that column;
:meth:`StoredSweep.summary` holds the per-sample class masks (4 bytes per sample) and the
selected values of one column at a time (8 bytes per sample, about twice that while its
quantiles are sorted).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._core import SweepError
from .montecarlo import (
    _FLAGS,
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
_TEMPORARY = re.compile(r"\.part-\d{19}-\d{19}\.parquet\.\d+\.tmp")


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


def write_chunk(directory: str | Path, plan: Any, start: int, table: NDArray[np.float64]) -> None:
    """Write the core's rows ``table`` of samples ``start, start + 1, ...`` to their file in
    ``directory`` (atomically: a temporary file renamed)."""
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
    temporary = final.with_name(f".{name}.{os.getpid()}.tmp")
    pq.write_table(pa.table(columns), temporary, compression="zstd")
    os.replace(temporary, final)


def _read_manifest(path: Path) -> dict[str, Any] | None:
    """The side file's contents, or None if ``path`` has none."""
    try:
        text = (path / MANIFEST).read_text()
    except FileNotFoundError:
        return None
    try:
        manifest = json.loads(text)
    except ValueError:
        manifest = None
    if not isinstance(manifest, dict) or manifest.get("format") != STORE_FORMAT:
        raise SweepError(f"{path / MANIFEST} is not the side file of a mares-ea sweep dataset")
    return manifest


def _write_manifest(directory: Path, manifest: dict[str, Any]) -> None:
    temporary = directory / f".{MANIFEST}.tmp"
    temporary.write_text(json.dumps(manifest))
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
    ours = {MANIFEST, f".{MANIFEST}.tmp"}
    foreign = [
        e.name
        for e in entries
        if e.name not in ours and not _PART.fullmatch(e.name) and not _TEMPORARY.fullmatch(e.name)
    ]
    if foreign:
        raise SweepError(
            f"store {directory} holds a sweep dataset and other files ({', '.join(foreign[:3])}); "
            "not overwriting: move them or give another directory"
        )
    # The side file last, so an interrupted overwrite still looks like one of ours.
    for e in entries:
        if e.name != MANIFEST:
            e.unlink()
    (directory / MANIFEST).unlink()
    return directory


class Writer:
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
        self.manifest = {
            "format": STORE_FORMAT,
            "version": STORE_VERSION,
            "complete": False,
            "n_samples": n_samples,
            "chunk_size": chunk_size,
            "parameter_names": list(plan.parameter_names),
            "metric_names": list(metrics),
            "n_eigenvalues": plan.n_eigenvalues,
            "info": info,
        }
        _write_manifest(self.directory, self.manifest)

    def finish(self) -> StoredSweep:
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

    def __iter__(self) -> Iterator[str]:
        return iter(self._sweep.metric_names)

    def __len__(self) -> int:
        return len(self._sweep.metric_names)


class StoredSweep:
    """A sweep in a Parquet dataset (see the module docs), read a column at a time.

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
        if missing or self.n_samples < 1 or chunk < 1:
            raise SweepError(f"{self.path / MANIFEST} does not describe a sweep's columns")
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
        pq = _pyarrow()
        for (start, stop), file in zip(self._ranges, self.files, strict=True):
            table = pq.read_table(file, columns=columns)
            if table.num_rows != stop - start:
                raise SweepError(f"{file} has {table.num_rows} rows, not {stop - start}")
            yield start, table

    def column(self, name: str, where: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """Column ``name`` over all samples, or over those where the boolean mask ``where``
        (``n_samples`` long) is true; read chunk by chunk, so only the selected values are
        kept."""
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
