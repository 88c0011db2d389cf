"""Wall time of a 24-setting `gpdm.search` with 1 and 2 local processes and a 2-worker Dask
LocalCluster.

Data: the six subject-07 walks of ``../shared`` (07_01, 07_02, 07_05, 07_09, 07_10, 07_11) at
30 Hz (``subsample(4)``), ``nips62``, as sequences of one model; the last quarter of each is
held out. Grid: latent_dim 2, 3, 4 × dynamics linear+rbf, rbf × order 1, 2 × learning map,
balanced (24 settings), ``max_iter`` 200, scored by generation (cheap beside a fit; the
forecast and fill scores infer the latents of every held-out window, which costs more than
the fit here). Each run fits and scores every setting from scratch (no resume file) and
refits none; the tables of the three runs must agree.

    OPENBLAS_NUM_THREADS=1 python benchmarks/search.py [--max-iter 200] [--score generation]
        [--quick]   (6 settings: latent_dim 2, 3, 4 × dynamics, order 1, map)
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import gpdm

CMU = Path(
    os.environ.get("GPDM_CMU_DIR", Path(__file__).resolve().parents[2] / "shared/data/cmu-mocap")
)
WALKS = ("07_01", "07_02", "07_05", "07_09", "07_10", "07_11")
GRID = {
    "latent_dim": [2, 3, 4],
    "dynamics": ["linear+rbf", "rbf"],
    "order": [1, 2],
    "learning": ["map", "balanced"],
}


def load() -> list[np.ndarray]:
    asf = CMU / "07" / "07.asf"
    motions = [gpdm.mocap.load_amc(asf, CMU / "07" / f"{w}.amc").subsample(4) for w in WALKS]
    return gpdm.mocap.PoseEncoder(preset="nips62").fit_transform(motions)


def timed(Ys, grid, score, max_iter, **engine) -> tuple[float, gpdm.SearchResult]:
    start = time.perf_counter()
    result = gpdm.search(
        Ys, grid, score=score, settings={"max_iter": max_iter}, refit=False, **engine
    )
    return time.perf_counter() - start, result


def same(a: gpdm.SearchResult, b: gpdm.SearchResult) -> float:
    """The largest relative difference of the ranking score between two runs' tables."""
    x = np.array([r[a.score] for r in a.records])
    y = np.array([r[b.score] for r in b.records])
    return float(np.nanmax(np.abs(x - y) / np.abs(x)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-iter", type=int, default=200)
    parser.add_argument(
        "--score", default="generation", help="generation (default: cheap, so the fits dominate)"
    )
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    grid = {"latent_dim": [2, 3, 4], "dynamics": ["linear+rbf", "rbf"]} if args.quick else GRID
    Ys = load()
    n = int(np.prod([len(v) for v in grid.values()]))
    print(f"{n} settings, {len(Ys)} walks, {sum(map(len, Ys))} frames, score {args.score}")
    one, base = timed(Ys, grid, args.score, args.max_iter, n_jobs=1)
    print(f"1 process: {one:.0f} s", flush=True)
    two, local2 = timed(Ys, grid, args.score, args.max_iter, n_jobs=2)
    print(f"2 processes: {two:.0f} s (speed-up {one / two:.2f})", flush=True)
    from distributed import Client, LocalCluster

    start = time.perf_counter()
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        up = time.perf_counter() - start
        dask, remote = timed(Ys, grid, args.score, args.max_iter, scheduler=client)
    print(
        f"2-worker LocalCluster: {dask:.0f} s (speed-up {one / dask:.2f}; cluster start "
        f"{up:.1f} s not included)"
    )
    print(
        f"largest relative score difference: 2 processes {same(base, local2):.1e}, "
        f"cluster {same(base, remote):.1e}"
    )
    fit_seconds = sum(r["seconds"] for r in base.records)
    print(f"fits and scores alone, summed over settings (1 process): {fit_seconds:.0f} s")
    print()
    print(base.to_markdown())


if __name__ == "__main__":
    main()
