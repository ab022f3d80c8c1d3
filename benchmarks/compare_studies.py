"""One policy of two study folders, paired on the same test balls (e.g. two DRL learners).

Run: ``.venv/bin/python benchmarks/compare_studies.py A B [--setup paper] [--policy drl]
[--check fit]``, where A and B are ``spinback reproduce`` output folders.

Two studies made with the same seeds stroke the same test balls (the evaluation balls come
from their own seed stream, not from the training's), so a policy of one can be paired ball by
ball with the same policy of the other, as the study's own paired tests pair two policies of
one study. That settles, for example, whether spinback's learner and the paper's learner
(``spinback reproduce --paper-setup-encoder paper``) differ in the paper's set-up.

The balls are checked, not assumed: the policy named by ``--check`` (one whose strokes do not
depend on training, ``fit`` by default) must have the very same per-ball errors in both
folders, for every seed and group the two share. Then, per group, the seeds pooled: exact
McNemar on the returns and the Wilcoxon signed-rank test on the landing distance
(:func:`spinback.experiments.stats.compare`, a failed return counted at 10 m). One line per
group goes to stdout: the balls only A's and only B's policy returned, the McNemar p, the
Wilcoxon p and the median landing difference A − B over the balls both returned.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.stats import compare


def _errors(study: Path, seed: int, group: str, setup: str, policy: str) -> EpisodeErrors:
    folder = study / f"seed-{seed}" / "groups" / group
    return EpisodeErrors.load(
        (folder / "paper" if setup == "paper" else folder) / f"errors_{policy}.npz"
    )


def _same_balls(a: EpisodeErrors, b: EpisodeErrors) -> bool:
    arrays = [k for k, v in vars(a).items() if isinstance(v, np.ndarray)]
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in arrays)


def _shared(a: Path, b: Path) -> tuple[list[int], list[str]]:
    """The seeds and groups evaluated in both folders."""

    def parts(study: Path) -> set[tuple[int, str]]:
        return {
            (int(p.parent.parent.name.removeprefix("seed-")), p.name)
            for p in study.glob("seed-*/groups/*")
            if (p / "evaluation.json").exists()
        }

    both = parts(a) & parts(b)
    return sorted({s for s, _ in both}), sorted({g for _, g in both})


def _p(p: float) -> str:
    return "p < 1e-300" if p < 1e-300 else f"p = {p:.2g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    parser.add_argument("--setup", choices=["spinback", "paper"], default="paper")
    parser.add_argument("--policy", default="drl")
    parser.add_argument("--check", default="fit", help="a policy that does not depend on training")
    args = parser.parse_args()
    seeds, groups = _shared(args.a, args.b)
    if not seeds:
        sys.exit(f"{args.a} and {args.b} share no evaluated seed and group")
    print(f"{args.policy}, {args.setup} set-up: A = {args.a}, B = {args.b}; seeds {seeds}")
    for group in groups:
        for seed in seeds:
            pair = [_errors(s, seed, group, args.setup, args.check) for s in (args.a, args.b)]
            if not _same_balls(*pair):
                sys.exit(
                    f"seed {seed} {group}: {args.check} differs, so the balls are not the same"
                )
        a = [_errors(args.a, s, group, args.setup, args.policy) for s in seeds]
        b = [_errors(args.b, s, group, args.setup, args.policy) for s in seeds]
        test = compare(a, b, names=("A", "B"))
        ret, land = test["success"], test["landing"]
        diff = land["median_difference_both_returned_m"]
        print(
            f"{group}: returned only by A {ret['a_only']}, only by B {ret['b_only']} "
            f"(McNemar {_p(ret['p'])}); landing Wilcoxon {_p(land['p'])}, median A − B "
            f"{'n/a' if diff is None else f'{1000 * diff:.1f} mm'} over {test['balls']} balls"
        )


if __name__ == "__main__":
    main()
