"""Online fine-training in the stand-in world: play a batch of strokes, log, fine-train, repeat.

:func:`finetune_online` is stage 2 of the real-world study
(:mod:`spinback.experiments.realworld`). Each round, the current policy plays a batch of real
strokes with Gaussian exploration noise on its spin (:class:`ExploringPolicy`); the strokes are
logged in the stroke-log format (:mod:`spinback.reality.strokes`). Then, in two stages:

1. **The racket stage** (the first ``racket_strokes`` strokes; none by default): the racket
   coefficients of the deploy function's model are calibrated on all strokes so far
   (:func:`spinback.reality.calibrate_racket`); the round's policy is the pre-trained actor
   deploying with them. A serve never touches the racket, so this is the one part of the
   model only the strokes can calibrate.
2. **The actor stage**: the racket stays as the last calibration left it, and the
   **pre-trained** run is fine-trained (:func:`spinback.learning.finetune.finetune`) on the
   strokes played since, every one made by that deploy function (a stroke's reward belongs to
   its (state, action) only under the deploy function that made its command), so that the
   policy after n strokes depends only on those n strokes.

The evaluator's η after every round (the real-world study's: η on its validation strokes, which
alone choose the final round) is the learning curve.

The loop's folder::

    strokes.csv           every stroke played so far (the stroke-log format)
    learning_curve.csv    one row per round: strokes used, the round's success and reward, η,
                          the stage
    racket/NN.json        the racket calibration after round NN (the racket stage)
    rounds/NN/            the run folder fine-tuned after round NN (what DrlPolicy.load reads)
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spinback._util.checks import check_integer
from spinback._util.io import atomic_write_text
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.control.estimate import FitConfig
from spinback.control.policies import FitPolicy
from spinback.control.types import StrokeDecision, StrokeRequest
from spinback.learning.agent import ACTION_SIZE
from spinback.learning.finetune import FinetuneConfig, finetune
from spinback.learning.policy import DrlPolicy
from spinback.physics import BallParams
from spinback.reality.racket_calibration import (
    RacketCalibration,
    RacketFitConfig,
    TooFewStrokesError,
    calibrate_racket,
)
from spinback.reality.strokes import StrokeLog, reward_from_log, write_strokes
from spinback.reality.world import RealWorld

__all__ = ["ExploringPolicy", "OnlineResult", "OnlineRound", "finetune_online"]

_STROKES = "strokes.csv"
_CURVE = "learning_curve.csv"


def _streams(seed: int) -> list[np.random.SeedSequence]:
    """The loop's world, exploration and fine-tuning streams: children of the fine-tuning
    stream of ``seed``."""
    seed = check_integer(seed, "seed", minimum=0)
    return seed_sequence(seed, SeedStream.FINETUNE).spawn(3)


@dataclass(frozen=True, eq=False)
class ExploringPolicy:
    """A DRL policy whose spin carries Gaussian exploration noise (the training's explore).

    Attributes:
        policy: the policy to explore around.
        noise: std of the noise on the actor's tanh output (units of the spin bound).
        rng: draws the noise (3 standard normals per ball, in ball order).
    """

    policy: DrlPolicy
    noise: float
    rng: np.random.Generator
    name: str = "drl-exploring"

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        """The policy's stroke for the action clip(π(s) + noise·ξ, −1, 1)."""
        enc, action = self.policy.encoded(request)
        noisy = action + self.noise * self.rng.standard_normal((len(enc.hit), ACTION_SIZE))
        return self.policy.deploy_actions(request, enc, np.clip(noisy, -1.0, 1.0))


@dataclass(frozen=True)
class OnlineRound:
    """One round of the online loop.

    Attributes:
        strokes: real strokes used so far (after this round's batch).
        batch_success: success rate of this round's (exploring) strokes.
        batch_reward: their mean reward.
        eta: η of the policy fine-tuned on all strokes so far, from ``evaluate`` (None when
            no evaluator was given). Round 0 (strokes 0) is the pre-trained policy.
        run_dir: that policy's run folder.
        params: the ball parameters its deploy function uses (the loop's, or the racket
            calibration's).
        stage: ``"pretrained"`` (round 0), ``"racket"`` or ``"actor"`` (module docstring).
        racket: the racket calibration made after this round (the racket stage), else None.
    """

    strokes: int
    batch_success: float | None
    batch_reward: float | None
    eta: float | None
    run_dir: Path
    params: BallParams = dataclasses.field(default_factory=BallParams)
    stage: str = "pretrained"
    racket: RacketCalibration | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "strokes": self.strokes,
            "batch_success": self.batch_success,
            "batch_reward": self.batch_reward,
            "eta": self.eta,
            "run_dir": str(self.run_dir),
            "params": self.params.to_dict(),
            "stage": self.stage,
            "racket": None if self.racket is None else self.racket.to_dict(),
        }


@dataclass(frozen=True)
class OnlineResult:
    """The online loop's learning curve and its final policy.

    Attributes:
        rounds: round 0 (the pre-trained policy) then one per batch of strokes.
        run_dir: the run folder of the final round's policy.
        log: every stroke played (also ``out_dir/strokes.csv``).
        params: the final round's deploy parameters.
        racket: the last racket calibration (None without a racket stage).
    """

    rounds: tuple[OnlineRound, ...]
    run_dir: Path
    log: StrokeLog
    params: BallParams = dataclasses.field(default_factory=BallParams)
    racket: RacketCalibration | None = None


def _write_curve(path: Path, rounds: Sequence[OnlineRound]) -> None:
    """The learning curve as CSV: one row per round (empty cells for None)."""

    def num(x: float | None) -> str:
        return "" if x is None else format(x, ".9g")

    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(("strokes", "batch_success", "batch_reward", "eta", "run_dir", "stage"))
    for r in rounds:
        writer.writerow(
            (
                r.strokes,
                num(r.batch_success),
                num(r.batch_reward),
                num(r.eta),
                r.run_dir.name,
                r.stage,
            )
        )
    atomic_write_text(path, text.getvalue())


def finetune_online(
    run_dir: str | Path,
    world: RealWorld,
    strokes: int,
    out_dir: str | Path,
    *,
    stroke_batch: int = 50,
    config: FinetuneConfig | None = None,
    seed: int = 0,
    params: BallParams | None = None,
    evaluate: Callable[[DrlPolicy], float] | None = None,
    progress: Callable[[int, int], None] | None = None,
    racket_strokes: int = 0,
    racket_fit: RacketFitConfig | None = None,
    fit: FitConfig | None = None,
) -> OnlineResult:
    """Play ``strokes`` real strokes in batches: calibrate the racket, then fine-train the actor.

    Each round plays ``stroke_batch`` strokes (the last one cut to fit) with the current
    policy and exploration noise and appends them to ``out_dir/strokes.csv`` (the stroke-log
    format). A round that ends within the first ``racket_strokes`` strokes calibrates the
    racket on all strokes so far (``out_dir/racket/NN.json``); every later round fine-trains
    the **pre-trained** run on the strokes played since the racket stage into
    ``out_dir/rounds/NN`` (module docstring). The curve (``out_dir/learning_curve.csv``)
    records after each round the strokes used and, with ``evaluate``, the η of the new policy.

    Args:
        run_dir: the pre-trained run.
        world: the stand-in world to play in.
        strokes: total real strokes (the budget).
        out_dir: the loop's folder (created).
        stroke_batch: strokes per round.
        config: fine-tuning hyperparameters (and the exploration noise).
        seed: seeds the world's draws, the exploration and the fine-tunings.
        params: ball parameters of the deploy function (default: the run's own); the racket
            stage calibrates their racket coefficients.
        evaluate: η of a policy on held-out balls (the study's validation strokes), called for
            the pre-trained policy and after every round.
        progress: called with (strokes done, strokes) after every round.
        racket_strokes: the racket stage's strokes (0: no racket stage, the actor is
            fine-tuned from the first round on).
        racket_fit: settings of the racket calibration.
        fit: the trajectory fit that estimates each logged stroke's hitting-plane state for
            the racket calibration (the lab's fit settings; FitConfig() by default).

    Returns:
        The learning curve and the final round's policy.
    """
    strokes = check_integer(strokes, "strokes")
    stroke_batch = check_integer(stroke_batch, "stroke_batch")
    racket_strokes = check_integer(racket_strokes, "racket_strokes", minimum=0)
    if not isinstance(world, RealWorld):
        raise ValueError(f"world must be a RealWorld, got {world!r}")
    config = config or FinetuneConfig()
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    world_seq, explore_seq, tune_seq = _streams(seed)
    world_rng = np.random.default_rng(world_seq)
    explore_rng = np.random.default_rng(explore_seq)
    tune_seeds = [int(s) for s in tune_seq.generate_state(-(-strokes // stroke_batch))]
    out_dir.mkdir(parents=True, exist_ok=True)

    current = run_dir
    policy = DrlPolicy.load(current, params=params)
    deploy_params = policy.params
    rounds = [
        OnlineRound(0, None, None, evaluate(policy) if evaluate else None, current, deploy_params)
    ]
    logs: list[StrokeLog] = []
    actor_from = 0  # index in logs of the first batch made by the racket the actor trains with
    racket: RacketCalibration | None = None
    done = 0
    for k, tune_seed in enumerate(tune_seeds, start=1):
        n = min(stroke_batch, strokes - done)
        explorer = ExploringPolicy(policy, config.exploration_noise, explore_rng)
        batch, _ = world.play(explorer, n, world_rng, first_id=done)
        logs.append(batch)
        done += n
        log = StrokeLog.concatenate(logs)
        write_strokes(out_dir / _STROKES, log)
        calibration = None
        if done <= racket_strokes:
            stage = "racket"
            base = rounds[0].params
            try:
                calibration = calibrate_racket(
                    log,
                    base,
                    FitPolicy(base, fit or FitConfig()),
                    lead=world.lead,
                    config=racket_fit,
                )
            except TooFewStrokesError:
                calibration = None  # too few returns yet: the racket stays as it is
            if calibration is not None:
                racket, deploy_params = calibration, calibration.params
                (out_dir / "racket").mkdir(exist_ok=True)
                atomic_write_text(
                    out_dir / "racket" / f"{k:02d}.json",
                    json.dumps(calibration.to_dict(), indent=2, allow_nan=False) + "\n",
                )
            actor_from = len(logs)
            current = run_dir
        else:
            stage = "actor"
            current = out_dir / "rounds" / f"{k:02d}"
            finetune(
                run_dir,
                StrokeLog.concatenate(logs[actor_from:]),
                current,
                config=config,
                seed=tune_seed,
                params=deploy_params,
            )
        policy = DrlPolicy.load(current, params=deploy_params)
        rounds.append(
            OnlineRound(
                strokes=done,
                batch_success=float(np.mean(batch.success)),
                batch_reward=float(np.mean(reward_from_log(batch))),
                eta=evaluate(policy) if evaluate else None,
                run_dir=current,
                params=deploy_params,
                stage=stage,
                racket=calibration,
            )
        )
        _write_curve(out_dir / _CURVE, rounds)
        if progress is not None:
            progress(done, strokes)
    return OnlineResult(
        rounds=tuple(rounds),
        run_dir=current,
        log=StrokeLog.concatenate(logs),
        params=deploy_params,
        racket=racket,
    )
