"""What any policy could reach through the paper's racket-motion module, with the truth in hand.

Run: ``.venv/bin/python benchmarks/paper_module_ceiling.py [--group 300-0-0-0] [--balls 1000]
[--grid 11]``.

In the paper's set-up a policy's only freedom is the spin it hands the inverse solver: the
stroke is the parabolic (drag-free) plan with zero outgoing spin, solved for that incoming
spin (:func:`spinback.control.planner.plan_stroke`, ``planner="parabolic"``), and the world
then plays it with the ball's true state. The oracle hands over the true spin. A learned
policy may hand over anything, which is why it can beat the oracle: the parabola's error
can be offset through the spin.

This script searches that freedom for each ball with its true hit state in hand: every spin
on a grid of ``--grid``³ points in [−2W, 2W]³ (the DRL actor's range, ``spin_bound_factor`` =
2), the true hit position and velocity. A ball counts as returnable when any grid spin lands
it on the table. The share of returnable balls is a lower estimate of this module's
ceiling: a finer grid can only add balls. It prints the oracle's η, the share of balls
returnable on the grid, and how many grid spins land each ball (median).
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from spinback.control.planner import plan_stroke
from spinback.env.episode import TaskConfig, play, sample_tasks
from spinback.env.groups import parse_group
from spinback.physics import BallParams


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--group", default="300-0-0-0")
    parser.add_argument("--balls", type=int, default=1000)
    parser.add_argument("--grid", type=int, default=11, help="grid points per spin axis")
    parser.add_argument("--seed", type=int, default=2024, help="seed of the serves")
    args = parser.parse_args()
    params = BallParams()
    tasks = sample_tasks(
        args.balls, TaskConfig(group=args.group), np.random.default_rng(args.seed), params
    )
    hit = tasks.hit
    w_range = parse_group(args.group).spin_range

    def lands(spin: np.ndarray) -> np.ndarray:
        command = plan_stroke(
            hit.p, hit.v, spin, tasks.target, tasks.net_height, params, planner="parabolic"
        )
        return play(tasks, command, params).outcome.success

    oracle = lands(hit.w)
    axis = np.linspace(-2.0 * w_range, 2.0 * w_range, args.grid)
    count = np.zeros(args.balls, dtype=np.int64)
    for wx, wy, wz in itertools.product(axis, axis, axis):
        count += lands(np.broadcast_to(np.array([wx, wy, wz]), hit.w.shape).copy())
    returnable = (count > 0) | oracle
    print(
        f"{args.group}, {args.balls} serves (seed {args.seed}), spin grid {args.grid}³ in "
        f"±{2 * w_range:g} rad/s: oracle η {100 * oracle.mean():.1f} %, returnable by some "
        f"grid spin or the true one {100 * returnable.mean():.1f} %, grid spins landing a ball "
        f"(median) {int(np.median(count))} of {args.grid**3}"
    )


if __name__ == "__main__":
    main()
