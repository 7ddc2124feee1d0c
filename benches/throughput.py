"""Monte Carlo throughput against the number of samples and of threads.

``python benches/throughput.py`` (in a release build: ``pip install .``) times
``monte_carlo`` on the paper's controller, +/-20 % on every MARES parameter, fixed gain, slope
scenario, for several sample counts on 1 thread and on every core, and writes
``bench-results/throughput.json`` and ``docs/throughput.png``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import mares_ea as ea
from mares_ea import mares

SAMPLES = (100, 300, 1_000, 3_000, 10_000, 30_000, 100_000)


def throughput(design, n: int, workers: int) -> float:
    unc = mares.uncertainty(0.2)
    ea.monte_carlo(design, unc, scenario="slope", n_samples=min(n, 200), seed=1, workers=workers)
    start = time.perf_counter()
    ea.monte_carlo(design, unc, scenario="slope", n_samples=n, seed=0, workers=workers)
    return n / (time.perf_counter() - start)


def main() -> None:
    design = mares.paper_design()
    cores = os.cpu_count() or 1
    threads = sorted({1, cores})
    rows = []
    for w in threads:
        for n in SAMPLES:
            rate = throughput(design, n, w)
            rows.append({"threads": w, "samples": n, "samples_per_s": rate})
            print(f"{w} thread(s), {n:>7} samples: {rate:>9,.0f} samples/s", flush=True)
    out = Path("bench-results")
    out.mkdir(exist_ok=True)
    (out / "throughput.json").write_text(json.dumps(rows, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for w in threads:
        pts = [(r["samples"], r["samples_per_s"]) for r in rows if r["threads"] == w]
        ax.plot(*zip(*pts, strict=True), "o-", label=f"{w} thread{'s' if w > 1 else ''}")
    ax.set_xscale("log")
    ax.set_ylim(bottom=0)
    ax.set_xlabel("samples per sweep")
    ax.set_ylabel("samples / s")
    ax.set_title("monte_carlo, slope scenario (4,001 RK4 steps), fixed gain", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(Path("docs") / "throughput.png", dpi=110)
    print("wrote bench-results/throughput.json and docs/throughput.png")


if __name__ == "__main__":
    main()
