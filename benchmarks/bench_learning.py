"""Decision latency of the trained DRL policy for one ball, and the learner's update cost.

Run: ``.venv/bin/python benchmarks/bench_learning.py [--run RUN_DIR] [--balls 300]`` (or
``make bench``). Without ``--run`` a small policy is trained first in a temporary folder (its
latency is that of any run: the networks have the same shapes).

Figures, on one core (torch and numba limited to one thread):

* one ball, 20 observed positions in → racket command out (``DrlPolicy.decide`` with N = 1):
  median and p99 over ``--balls`` balls, each decided alone, for the aerodynamic planner (the
  default) and the paper's parabolic one, and the networks alone (normalise, LSTM, head,
  actor); beside the 5 ms that a 200 Hz camera leaves per frame;
* one agent update (twin critics, and the delayed actor every second step) at minibatch 256,
  and one encoder pre-training step (LSTM forward + backward + Adam) at minibatch 256 and 512.

The machine may be shared: read the figures as orders of magnitude.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numba
import numpy as np
import torch

from spinback.control.types import StrokeRequest
from spinback.env.episode import TaskConfig, sample_tasks
from spinback.learning.agent import Agent, ReplayBuffer
from spinback.learning.config import TrainConfig
from spinback.learning.encoder import TrajectoryEncoder
from spinback.learning.nets import build
from spinback.learning.policy import DrlPolicy
from spinback.learning.train import train
from spinback.physics import BallParams

FRAME_BUDGET_MS = 5.0  # a 200 Hz camera


def _quick_run(folder: Path) -> Path:
    config = TrainConfig(
        episodes=2000,
        encoder_samples=5000,
        encoder_steps=300,
        encoder_head_steps=300,
        warmup_episodes=500,
        episodes_per_batch=250,
        updates_per_batch=50,
    )
    train(config, folder)
    return folder


def _percentiles(times: list[float]) -> str:
    ms = np.asarray(times) * 1e3
    return f"median {np.median(ms):7.3f} ms   p99 {np.percentile(ms, 99):7.3f} ms"


def _per_ball(fn: Callable[[StrokeRequest], object], requests: list[StrokeRequest]) -> list[float]:
    fn(requests[0])  # warm-up (numba, torch)
    times = []
    for req in requests:
        t0 = time.perf_counter()
        fn(req)
        times.append(time.perf_counter() - t0)
    return times


def _step_time(step: Callable[[], object], rounds: int = 30) -> float:
    for _ in range(3):
        step()
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=None, help="a finished training run folder")
    parser.add_argument("--balls", type=int, default=300, help="balls decided one at a time")
    args = parser.parse_args()
    torch.set_num_threads(1)
    numba.set_num_threads(1)

    with tempfile.TemporaryDirectory() as tmp:
        run = args.run or _quick_run(Path(tmp) / "run")
        policy = DrlPolicy.load(run)
    params = BallParams()
    tasks = sample_tasks(args.balls, TaskConfig(), np.random.default_rng(0), params)
    requests = [tasks.select(np.array([i])).request() for i in range(args.balls)]

    print(f"decision latency, one ball, one core ({args.balls} balls; 200 Hz frame = 5 ms)")
    nets = _per_ball(policy.estimate, requests)
    print(f"  networks only (normalise, LSTM, head, actor)  {_percentiles(nets)}")
    for planner in ("aerodynamic", "parabolic"):
        chosen = replace(policy, planner=planner)
        times = _per_ball(chosen.decide, requests)
        print(f"  decide, {planner:<11} planner               {_percentiles(times)}")

    config = TrainConfig()
    agent = Agent(50, config, torch.Generator().manual_seed(0))
    buffer = ReplayBuffer(config.buffer_size, 50)
    rng = np.random.default_rng(0)
    n = config.buffer_size
    buffer.add(torch.randn(n, 50), rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, n))
    update = _step_time(lambda: agent.update(buffer, rng), rounds=200)
    print(
        f"agent update (critics, actor every 2nd), batch {config.batch_size}: {1e3 * update:.2f} ms"
    )
    encoder = build(TrajectoryEncoder, torch.Generator().manual_seed(0))
    optimizer = torch.optim.Adam(encoder.parameters())
    for batch in (256, 512):
        x, y = torch.randn(batch, 20, 3), torch.randn(batch, 6)

        def step(x: torch.Tensor = x, y: torch.Tensor = y) -> None:
            loss = ((encoder(x)[1] - y) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()

        print(f"encoder step (LSTM fwd+bwd+Adam), batch {batch}: {1e3 * _step_time(step):.2f} ms")


if __name__ == "__main__":
    main()
