"""One tuning run of the learner: train on the tuning seed, score drl and fit on its test balls.

Run: ``.venv/bin/python benchmarks/tune_learner.py TAG GROUP ['{"episodes": 20000, ...}']``.
The JSON holds TrainConfig fields to change (``"lead": 0.15`` tunes the streaming learner
against ``stream-fit``). ``--planner parabolic`` deploys both policies through that planner
(the paper's racket-motion module; train with ``"planner": "parabolic"`` too). Training uses
seed 100 and the scores use seed 100's own test balls: the study reports seeds 0, 1, 2..., so
no setting is chosen on a reported seed's balls. The run folder is ``runs/tune/TAG-GROUP``
(replaced); one JSON line goes to stdout.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

from spinback.experiments.evaluate import evaluate_policy, make_policy
from spinback.learning.config import TrainConfig
from spinback.learning.train import train
from spinback.physics import BallParams

#: The tuning seed: training and test balls (never one the study reports).
TUNING_SEED = 100
_KEYS = ("eta", "landing_error_median_all_m", "spin_error_std_rad_s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tag")
    parser.add_argument("group")
    parser.add_argument("changes", nargs="?", default="{}", help="TrainConfig fields, JSON")
    parser.add_argument("--test-episodes", type=int, default=1000)
    parser.add_argument("--planner", default=None, help="deploy with this planner")
    args = parser.parse_args()
    changes = json.loads(args.changes)
    out = Path("runs/tune") / f"{args.tag}-{args.group}"
    shutil.rmtree(out, ignore_errors=True)
    config = TrainConfig.from_dict({**changes, "group": args.group, "seed": TUNING_SEED})
    start = time.perf_counter()
    result = train(config, out)
    wall = time.perf_counter() - start
    baseline = "fit" if config.lead is None else "stream-fit"
    rows = {}
    for name, policy in (
        ("drl", make_policy("drl", args.group, BallParams(), planner=args.planner, checkpoint=out)),
        (baseline, make_policy(baseline, args.group, BallParams(), planner=args.planner)),
    ):
        evaluation = evaluate_policy(
            policy,
            args.group,
            episodes=args.test_episodes,
            seed=TUNING_SEED,
            lead=config.lead,
        )
        rows[name] = {k: evaluation.results.get(k) for k in _KEYS}
    line = {"tag": args.tag, "group": args.group, "wall_s": round(wall, 1), **rows}
    print(json.dumps({**line, "phases_s": result.wall_s, "encoder": result.encoder}))


if __name__ == "__main__":
    main()
