"""The trajectory fit's two engines: milliseconds per ball, and how closely they agree.

Run: ``.venv/bin/python benchmarks/bench_fit.py [--group 300-2-2-5] [--balls 500 3000]
[--rounds 2] [--threads 1]`` (``make bench`` runs the defaults). For the streaming window
(every frame until 150 ms before the hit, through the bounce) and the paper's 20 frames, with
the ``fit`` policies' settings for the group (``FitConfig.for_window``), it prints for each
batch size:

* the milliseconds per ball of ``estimate_hit_state`` with ``engine="numpy"`` and
  ``engine="compiled"`` (best of ``--rounds`` after a warm-up call; numba on ``--threads``
  threads, one as in a study's worker);
* their agreement on the largest batch: the share of balls whose predicted hit position
  agrees to 1e-6 m, the 99th percentile and the largest distance between the two, and each
  engine's median distance to the true hit.

The machine may be shared: the ratios within one run are what to read.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numba
import numpy as np

from spinback.control.estimate import ENGINES, FitConfig, estimate_hit_state
from spinback.env.episode import TaskConfig, sample_tasks
from spinback.env.groups import parse_group
from spinback.physics import BallParams


def _timed(call: Callable[[], Any], rounds: int) -> tuple[float, Any]:
    """The fastest of ``rounds`` calls (seconds) after a warm-up call, and the result."""
    out = call()  # warm-up: numba compiles on the first use
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--group", default="300-2-2-5")
    ap.add_argument("--balls", type=int, nargs="+", default=[500, 3000])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    params = BallParams()
    group = parse_group(args.group)
    n_max = max(args.balls)
    print(f"group {args.group}, numba threads {args.threads}; ms per ball, best of {args.rounds}")
    print("window     | balls | numpy | compiled | ratio")
    for lead in (0.15, None):
        window = "streaming" if lead is not None else "paper"
        fit = FitConfig.for_window(group.spin_range, group.noise_mm, streaming=lead is not None)
        task = TaskConfig(group=args.group, lead=lead)
        tasks = sample_tasks(n_max, task, np.random.default_rng(0), params)
        req = tasks.request()
        results = {}
        for n in sorted(args.balls):
            times = None if req.times is None else req.times[:n]
            per_ball = {}
            for engine in ENGINES:
                call = partial(
                    estimate_hit_state,
                    *(req.positions[:n], req.obs_dt, req.y_hit, params, fit),
                    times=times,
                    engine=engine,
                )
                took, results[engine] = _timed(call, args.rounds)
                per_ball[engine] = 1e3 * took / n
            ratio = per_ball["compiled"] / per_ball["numpy"]
            print(
                f"{window:10s} | {n:5d} | {per_ball['numpy']:5.3f} | "
                f"{per_ball['compiled']:8.3f} | {ratio:5.2f}"
            )
        (a, _), (b, _) = results["numpy"], results["compiled"]
        gap = np.linalg.norm(a.p - b.p, axis=1)
        err = [1e3 * np.median(np.linalg.norm(h.p - tasks.hit.p, axis=1)) for h in (a, b)]
        print(
            f"  agreement over {n_max} balls: {100 * np.mean(gap < 1e-6):.1f} % within 1e-6 m, "
            f"p99 {np.quantile(gap, 0.99):.2e} m, max {gap.max():.2e} m; median error to the "
            f"true hit {err[0]:.3f} mm (numpy), {err[1]:.3f} mm (compiled)"
        )


if __name__ == "__main__":
    main()
