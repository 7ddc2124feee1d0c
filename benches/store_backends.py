"""A sweep streamed to a Parquet store: the local backend against Dask on the same cores.

``python benches/store_backends.py [n_samples] [chunk_size]`` (default 1,000,000 and 50,000;
in a release build, ``pip install '.[store]' dask distributed``) runs the paper controller's
fixed-gain slope sweep over ``mares.uncertainty(0.2)`` (seed 0) into a store twice: on the
local backend with every core, then on a ``LocalCluster`` of one single-threaded worker
process per core. It prints both throughputs and their ratio (issue 14's target: Dask at
least 80 % of local), then checks that the two stores hold the same rows bit for bit and give
the same ``summary()``. The stores are written to a temporary directory and removed.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import mares_ea as ea
from mares_ea import mares


def timed_sweep(store: Path, n: int, chunk: int, **backend) -> float:
    design = mares.paper_design()
    start = time.perf_counter()
    ea.monte_carlo(
        design,
        mares.uncertainty(0.2),
        scenario="slope",
        n_samples=n,
        seed=0,
        chunk_size=chunk,
        store=store,
        **backend,
    )
    return n / (time.perf_counter() - start)


def main() -> None:
    from dask.distributed import Client, LocalCluster

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    chunk = int(sys.argv[2]) if len(sys.argv) > 2 else 50_000
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        local_store, dask_store = Path(tmp) / "local", Path(tmp) / "dask"
        local = timed_sweep(local_store, n, chunk, workers=cores)
        print(f"local, {cores} threads:  {local:>9,.0f} samples/s", flush=True)
        with (
            LocalCluster(n_workers=cores, threads_per_worker=1, dashboard_address=":0") as cluster,
            Client(cluster) as client,
        ):
            # The workers import mares_ea on their first task: a small warm-up sweep.
            ea.monte_carlo(
                mares.paper_design(),
                mares.uncertainty(0.2),
                scenario="slope",
                n_samples=2 * cores,
                seed=1,
                backend="dask",
                client=client,
            )
            dask = timed_sweep(dask_store, n, chunk, backend="dask", client=client)
        print(f"dask, {cores} workers:  {dask:>9,.0f} samples/s", flush=True)
        print(f"dask / local: {dask / local:.2f}")
        a, b = ea.SweepResult.open(local_store), ea.SweepResult.open(dask_store)
        same = all(np.array_equal(a.column(c), b.column(c), equal_nan=True) for c in a.columns)
        print(f"rows identical: {same}; summaries equal: {a.summary() == b.summary()}")


if __name__ == "__main__":
    main()
