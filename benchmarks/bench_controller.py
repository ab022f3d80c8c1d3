"""Latency of the stroke controller: simulated and recorded balls replayed frame by frame.

Run: ``.venv/bin/python benchmarks/bench_controller.py [--balls 150] [--repeats 3]`` (or
``make bench``). One core: numba and torch on one thread, one ball at a time.

Figures (microseconds: median / p99 / max):

* ``update``: every call of ``StrokeController.update`` that returned no decision;
* ``decision``: the calls that returned one (estimate → plan → racket, the frame's own work
  included), for ``stream-fit`` and for a ``DrlPolicy`` (untrained networks of the trained
  shapes: the networks cost the same; the plan of an untrained actor's spin may take more
  Newton iterations): the paper's encoder (torch, then the compiled plan), the physics
  encoder fed the controller's fit (its networks compiled, ``learning/_inference.py``, read
  in the controller's buffers), and the physics encoder fitting the frames again (another
  fit setting: the batched path);
* ``first update``: a fresh process: ``from spinback import StrokeController``, construction,
  then the first ``update`` (numba's on-disk cache must exist: run once before);
* agreement with the batched stream-fit: the controller's frames of each ball given to
  ``make_policy("stream-fit")``, the commands compared and both played in the simulated world
  (``--agreement`` balls per group; 0 skips it).

Each ball is replayed ``--repeats`` times from a fresh state; the computation is the same
every time, so the per-call minimum over the repeats is the cost of the work itself, and the
first replay's raw times also hold what a shared machine adds (preemption by other
processes, several milliseconds at a time). Both are printed, with the load average. The
targets: update p99 ≤ 100 µs, decision p99 ≤ 0.5 ms (stream-fit) and ≤ 1 ms (DRL), first
update ≤ 1 s.

Last measured (``--balls 150 --agreement 0``, 2 vCPUs, quiet: load average 0.9-1.1 with the
benchmark itself; µs, median / p99 / max, min over replays; the code before and after the
warm decision damping, the 3-iteration budget and the 8-flight Jacobians near the table,
alternated twice): decision stream-fit 293 / 456-470 / 517-562 → 239-248 / 411-423 / 511-516
(simulated), 229-230 / 331-346 / 374-387 → 211-223 / 319-322 / 385-395 (recorded); physics
DRL fed the fit 397-405 / 570-655 → 358-362 / 557-565; paper-encoder DRL 450-466 / 677-718
→ 408-410 / 613-626; update 42-43 / 82-83 / 105-107 → 41-42 / 73-75 / 98-101 (simulated).
docs/performance.md keeps the tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

import numba
import numpy as np

from spinback.calibrate import load_datasets
from spinback.control.controller import StrokeController
from spinback.control.types import RacketCommand
from spinback.env.episode import TaskConfig, play, sample_tasks
from spinback.env.observe import frames_before
from spinback.experiments.evaluate import make_policy
from spinback.experiments.replay import (
    RECORDED_NOISE,
    RECORDED_SPIN_RANGE,
    RECORDED_WINDOW,
    evaluation_frame,
    recorded_fit_config,
)
from spinback.physics import BallParams

FIRST_UPDATE = """
import time
t0 = time.perf_counter()
from spinback import StrokeController
ctl = StrokeController()
t1 = time.perf_counter()
ctl.update(0.0, (0.0, -1.3, 0.3))
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def _stats(x: Sequence[float]) -> str:
    us = np.asarray(x) * 1e6
    if us.size == 0:
        return "—"
    return f"{np.median(us):7.0f} / {np.percentile(us, 99):7.0f} / {us.max():7.0f}"


def _replay(
    make: Callable[[], StrokeController], streams: list[tuple[np.ndarray, np.ndarray]], repeats: int
) -> tuple[list[float], list[float], list[float], list[float]]:
    """(update raw, decision raw, update min-of-repeats, decision min-of-repeats), s."""
    raw_u, raw_d, min_u, min_d = [], [], [], []
    ctl = make()
    for times, positions in streams:
        runs = []
        for _ in range(repeats):
            ctl.reset()
            calls = []
            for t, p in zip(times, positions, strict=True):
                due = ctl.decision_due
                start = time.perf_counter()
                decision = ctl.update(t, p)
                took = time.perf_counter() - start
                # A decision call: one that returned a command, or found none when it was due.
                calls.append((took, decision is not None or (ctl.decision_due and not due)))
                if decision is not None or ctl.status in ("committed", "declined"):
                    break
            runs.append(calls)
        first = runs[0]
        if any(len(r) != len(first) for r in runs):
            raise RuntimeError("a replay took another path: the controller is not deterministic")
        best = np.min(np.array([[c[0] for c in r] for r in runs]), axis=0)
        for (took, decided), low in zip(first, best, strict=True):
            (raw_d if decided else raw_u).append(took)
            (min_d if decided else min_u).append(low)
    return raw_u, raw_d, min_u, min_d


def _simulated(groups: Sequence[str], balls: int) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for j, group in enumerate(groups):
        config = TaskConfig(group=group, lead=0.0)  # every frame: the controller cuts
        tasks = sample_tasks(balls, config, np.random.default_rng(100 + j), BallParams())
        req = tasks.request()
        for i in range(balls):
            keep = np.isfinite(req.times[i])
            out.append((req.times[i][keep], req.positions[i][keep]))
    return out


def _drl_policy():  # type: ignore[no-untyped-def]
    import torch

    from spinback.learning.agent import Actor
    from spinback.learning.encoder import TrajectoryEncoder
    from spinback.learning.nets import build
    from spinback.learning.policy import DrlPolicy

    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(0)
    encoder = build(lambda: TrajectoryEncoder(50, (64, 64)), g).eval()
    actor = build(lambda: Actor(50, (64, 64)), g).eval()
    return DrlPolicy(encoder, actor, 200.0, 1.57, 0.008, 20, params=BallParams())


def _drl_physics_policy():  # type: ignore[no-untyped-def]
    import torch

    from spinback.control.estimate import FitConfig
    from spinback.learning.agent import Actor
    from spinback.learning.encoder import PhysicsEncoder
    from spinback.learning.nets import build
    from spinback.learning.policy import DrlPolicy

    g = torch.Generator().manual_seed(0)
    encoder = build(lambda: PhysicsEncoder(frames=20), g).eval()
    actor = build(lambda: Actor(encoder.state_size, (64, 64)), g).eval()
    fit = FitConfig.for_window(100.0, (1.0, 1.0, 3.0), streaming=True)
    return DrlPolicy(
        encoder, actor, 200.0, 1.57, 0.008, 20, params=BallParams(), fit=fit, lead=0.15
    )


def _commands(rows: list[tuple[np.ndarray, np.ndarray, bool]]) -> RacketCommand:
    n = len(rows)
    return RacketCommand(
        velocity=np.array([r[0] for r in rows]),
        normal=np.array([r[1] for r in rows]),
        alpha=np.zeros(n),
        beta=np.zeros(n),
        feasible=np.array([r[2] for r in rows]),
        issue=np.zeros(n, dtype=np.int8),
        planned_v=np.zeros((n, 3)),
        residual_spin=np.zeros((n, 3)),
    )


def _agreement(group: str, balls: int) -> None:
    """The controller against the batched stream-fit on the controller's own frames."""
    params = BallParams()
    policy = make_policy("stream-fit", group, params)
    ctl = StrokeController(params, fit=policy.fit)
    tasks = sample_tasks(
        balls, TaskConfig(group=group, lead=0.0), np.random.default_rng(2024), params
    )
    req = tasks.request()
    cut = frames_before(tasks.hit.t, ctl.config.lead, interval=ctl.config.camera_interval) - 1
    mine, theirs, dv, dp, offset = [], [], [], [], []
    for i in range(balls):
        ctl.reset()
        decision, k = None, -1
        for k in range(req.times.shape[1]):
            if not np.isfinite(req.times[i, k]):
                break
            decision = ctl.update(req.times[i, k], req.positions[i, k])
            if decision is not None:
                break
        batched = policy.decide(ctl.request())
        ok = bool(batched.command.feasible[0])
        theirs.append((batched.command.velocity[0], batched.command.normal[0], ok))
        if decision is None:
            mine.append((np.zeros(3), np.array([0.0, -1.0, 0.0]), False))
            continue
        offset.append(k - cut[i])
        mine.append((decision.command.velocity[0], decision.command.normal[0], True))
        if ok:
            dv.append(np.abs(decision.command.velocity - batched.command.velocity).max())
            diff = np.abs(decision.hit.p - batched.hit_estimate.p)[0, [0, 2]]
            dp.append(np.max(diff / decision.hit_std[[1, 3]]))
    dv_a, dp_a, off = np.array(dv), np.array(dp), np.array(offset)
    print(
        f"  {group}: {len(off)}/{balls} decided, decision frame − study cut "
        + ", ".join(f"{v:+d}: {int((off == v).sum())}" for v in np.unique(off))
    )
    print(
        f"    |ΔV_R| m/s median {np.median(dv_a):.1e} p95 {np.percentile(dv_a, 95):.1e} "
        f"max {dv_a.max():.1e}; hit (x, z) Δ/σ median {np.median(dp_a):.1e} "
        f"p95 {np.percentile(dp_a, 95):.1e} max {dp_a.max():.2f} "
        f"({100 * np.mean(dp_a < 1e-3):.0f} % below 1e-3 σ)"
    )
    for name, rows in (("controller", mine), ("batched", theirs)):
        result = play(tasks, _commands(rows), params)
        ok = result.outcome.success
        med = np.median(np.linalg.norm(result.landing_error[ok], axis=1)) * 1e3
        print(f"    {name:<10} η {100 * ok.mean():.1f} %, median landing error {med:.1f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--balls", type=int, default=150, help="simulated balls per group")
    parser.add_argument("--repeats", type=int, default=3, help="replays of each ball")
    parser.add_argument("--agreement", type=int, default=200, help="balls per group (0: skip)")
    args = parser.parse_args()
    numba.set_num_threads(1)
    load = os.getloadavg()
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} (1 min) at the start")

    times = []
    for _ in range(3):
        out = subprocess.run(
            [sys.executable, "-c", FIRST_UPDATE], capture_output=True, text=True, check=True
        ).stdout.split()
        times.append((float(out[0]), float(out[1])))
    imp, first = np.median(np.array(times), axis=0)
    print(
        f"fresh process: import + construction {imp:.2f} s, then the first update "
        f"{1e3 * first:.2f} ms (median of 3; target ≤ 1 s)"
    )

    params = BallParams()
    fit = make_policy("stream-fit", "100-1-1-3", params).fit
    sim = _simulated(("100-1-1-3", "300-2-2-5"), args.balls)
    recorded = []
    for trajectories in load_datasets().values():
        for tr in trajectories:
            k = evaluation_frame(tr) + 1
            recorded.append((tr.t[:k], tr.positions[:k], float(tr.positions[k - 1, 1])))
    print(
        f"\n{len(sim)} simulated balls (100-1-1-3, 300-2-2-5; 8 ms camera, lead 150 ms), "
        f"{len(recorded)} recorded (shipped MPI data), {args.repeats} replays each"
    )
    print("µs, median / p99 / max         raw (first replay)        min over replays")

    def line(name: str, result: tuple[list[float], ...]) -> None:
        ru, rd, mu, md = result
        print(f"  {name:<26} update   {_stats(ru)}   {_stats(mu)}   ({len(ru)} calls)")
        print(f"  {'':<26} decision {_stats(rd)}   {_stats(md)}   ({len(rd)} calls)")

    line(
        "stream-fit, simulated",
        _replay(lambda: StrokeController(params, fit=fit), sim, args.repeats),
    )
    rec_results = ([], [], [], [])
    for t, p, y_eval in recorded:
        steps = np.diff(t)

        def make(y_eval: float = y_eval, steps: np.ndarray = steps):  # type: ignore[no-untyped-def]
            return StrokeController(
                params,
                y_hit=y_eval,
                table="net-free",
                camera_interval=float(np.median(steps)),
                fit=recorded_fit_config(RECORDED_NOISE, RECORDED_SPIN_RANGE),
                max_speed=1e6,
                window=RECORDED_WINDOW,
            )

        for acc, part in zip(rec_results, _replay(make, [(t, p)], args.repeats), strict=True):
            acc.extend(part)
    line("stream-fit, recorded", rec_results)
    try:
        policy = _drl_policy()
    except ImportError:
        print("  drl: torch is not installed")
    else:
        line(
            "drl (planned compiled), sim",
            _replay(lambda: StrokeController(params, policy=policy), sim, args.repeats),
        )
        physics = _drl_physics_policy()
        line(
            "drl physics (fed the fit), sim",
            _replay(
                lambda: StrokeController(params, policy=physics, fit=physics.fit),
                sim,
                args.repeats,
            ),
        )
        # Another fit setting than the policy's: the policy fits the frames itself (batched).
        refit = dataclasses.replace(
            physics.fit, decrement_tolerance=physics.fit.decrement_tolerance * 0.5
        )
        line(
            "drl physics (own refit), sim",
            _replay(
                lambda: StrokeController(params, policy=physics, fit=refit),
                sim,
                args.repeats,
            ),
        )
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} (1 min) after the latencies")
    if args.agreement:
        print("\nagreement with the batched stream-fit on the same frames (lead 150 ms)")
        for group in ("100-1-1-3", "300-2-2-5"):
            _agreement(group, args.agreement)


if __name__ == "__main__":
    main()
