"""A sweep on a Dask cluster.

``monte_carlo(..., backend="dask")`` splits the sample range into chunks that run as Dask
tasks; each sample's random stream depends only on the seed and its index, so the result is
bit-identical to the local backend's whatever the workers or the chunk size. This example
starts a local cluster of two single-threaded worker processes (for a real cluster, connect
``Client("tcp://scheduler:8786")`` instead; the workers need mares-ea installed), sweeps the
paper's design on it and checks the result against the local sweep.

Run from any directory. ``MARES_EA_EXAMPLE_QUICK=1`` sweeps 2,000 samples instead of
200,000.
"""

import os

import numpy as np
from dask.distributed import Client, LocalCluster

import mares_ea as ea
from mares_ea import mares

QUICK = os.environ.get("MARES_EA_EXAMPLE_QUICK") == "1"
N = 2_000 if QUICK else 200_000


def main() -> None:
    design = mares.paper_design()
    uncertainty = mares.uncertainty(relative=0.2)
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        on_dask = ea.monte_carlo(
            design,
            uncertainty,
            scenario="slope",
            n_samples=N,
            seed=0,
            backend="dask",
            client=client,
            chunk_size=N // 8,
        )
    local = ea.monte_carlo(design, uncertainty, scenario="slope", n_samples=N, seed=0)
    print(on_dask.summary())
    same = all(
        np.array_equal(on_dask.metrics[k], local.metrics[k], equal_nan=True) for k in local.metrics
    )
    print(f"Dask and local sweeps bit-identical: {same}")
    assert same


if __name__ == "__main__":  # worker processes import this file: start the cluster only once
    main()
