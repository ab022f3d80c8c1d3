"""Choosing the racket stage's stroke count on the tuning seed: validation η of fit-racket.

Run: ``.venv/bin/python benchmarks/tune_racket.py [--lead 0.15] [--strokes 0 50 100 150 292]``.

In the default model-error world, on the tuning seed (100; the real-world study reports seeds
0, 1, 2...): calibrate the flight from 100 serves as the study does, play 292 strokes with the
fit policy, calibrate the racket (:func:`spinback.reality.calibrate_racket`) on the first N of
them, and score the fit policy with that racket on the seed's **validation** strokes. One JSON
line per lead goes to stdout: N → validation η. ``RealWorldStudyConfig.racket_strokes`` was set
from this (the smallest N whose η is within the validation set's noise of the best).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from spinback.control.estimate import FitConfig
from spinback.control.policies import FitPolicy
from spinback.experiments.realworld import (
    LabCamera,
    calibrate_world,
    errors_of,
    world_validation_rng,
)
from spinback.reality import RealWorld, calibrate_racket
from spinback.reality.world_file import default_world

#: The tuning seed (never one the study reports).
TUNING_SEED = 100


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lead", type=float, action="append", help="s; repeatable")
    parser.add_argument("--strokes", type=int, nargs="+", default=[0, 50, 100, 150, 292])
    parser.add_argument("--validation-strokes", type=int, default=200)
    args = parser.parse_args()
    for lead in args.lead or [0.15, None]:
        lab = LabCamera(lead=lead)
        world = RealWorld(default_world()).with_lead(lead)
        params = calibrate_world(world, 100, TUNING_SEED, lab=lab).params
        fit = FitConfig.for_window(100.0, lab.noise_mm, streaming=lead is not None)
        log, _ = world.play(
            FitPolicy(params, fit), max(args.strokes), np.random.default_rng([TUNING_SEED, 7])
        )

        def validation_eta(p, fit=fit, world=world) -> float:
            rng = world_validation_rng(TUNING_SEED)
            result = world.play(FitPolicy(p, fit), args.validation_strokes, rng)[1]
            return float(np.mean(errors_of(result).success))

        row = {}
        for n in args.strokes:
            racket = params
            if n:
                cal = calibrate_racket(
                    log.select(np.arange(n)), params, FitPolicy(params, fit), lead=lead
                )
                racket = cal.params
            row[str(n)] = validation_eta(racket)
        print(json.dumps({"lead_s": lead, "seed": TUNING_SEED, "validation_eta": row}))


if __name__ == "__main__":
    main()
