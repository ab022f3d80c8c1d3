"""Online fine-training in the stand-in world: play a batch of strokes, log, fine-train, repeat.

:func:`finetune_online` is stage 2 of the real-world study
(:mod:`spinback.experiments.realworld`). Each round, the current policy plays a batch of real
strokes with Gaussian exploration noise on its spin (:class:`ExploringPolicy`); the strokes are
logged in the stroke-log format (:mod:`spinback.reality.strokes`) and the **pre-trained** run is
fine-trained on all strokes so far (:func:`spinback.learning.finetune.finetune`), so that the
policy after n strokes depends only on those n strokes. The evaluator's η after every round
(the real-world study's: η on its validation strokes, which alone choose the final round) is
the learning curve.

The loop's folder::

    strokes.csv           every stroke played so far (the stroke-log format)
    learning_curve.csv    one row per round: strokes used, the round's success and reward, η
    rounds/NN/            the run folder fine-tuned after round NN (what DrlPolicy.load reads)
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spinback._util.checks import check_integer
from spinback._util.io import atomic_write_text
from spinback._util.seeds import SeedStream, seed_sequence
from spinback.control.types import StrokeDecision, StrokeRequest
from spinback.learning.agent import ACTION_SIZE
from spinback.learning.finetune import FinetuneConfig, finetune
from spinback.learning.policy import DrlPolicy
from spinback.physics import BallParams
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
    """

    strokes: int
    batch_success: float | None
    batch_reward: float | None
    eta: float | None
    run_dir: Path

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {**dataclasses.asdict(self), "run_dir": str(self.run_dir)}


@dataclass(frozen=True)
class OnlineResult:
    """The online loop's learning curve and its final policy.

    Attributes:
        rounds: round 0 (the pre-trained policy) then one per batch of strokes.
        run_dir: the run folder of the final fine-tuned policy.
        log: every stroke played (also ``out_dir/strokes.csv``).
    """

    rounds: tuple[OnlineRound, ...]
    run_dir: Path
    log: StrokeLog


def _write_curve(path: Path, rounds: Sequence[OnlineRound]) -> None:
    """The learning curve as CSV: one row per round (empty cells for None)."""

    def num(x: float | None) -> str:
        return "" if x is None else format(x, ".9g")

    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(("strokes", "batch_success", "batch_reward", "eta", "run_dir"))
    for r in rounds:
        writer.writerow(
            (r.strokes, num(r.batch_success), num(r.batch_reward), num(r.eta), r.run_dir.name)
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
) -> OnlineResult:
    """Play ``strokes`` real strokes in batches, fine-training on all of them after each batch.

    Each round plays ``stroke_batch`` strokes (the last one cut to fit) with the current
    policy and exploration noise, appends them to ``out_dir/strokes.csv`` (the stroke-log
    format), and fine-trains the **pre-trained** run on all strokes so far into
    ``out_dir/rounds/NN`` (so that the policy after n strokes depends only on those n strokes).
    The curve (``out_dir/learning_curve.csv``) records after each round the strokes used and,
    with ``evaluate``, the η of the new policy.

    Args:
        run_dir: the pre-trained run.
        world: the stand-in world to play in.
        strokes: total real strokes (the budget).
        out_dir: the loop's folder (created).
        stroke_batch: strokes per round.
        config: fine-tuning hyperparameters (and the exploration noise).
        seed: seeds the world's draws, the exploration and the fine-tunings.
        params: ball parameters of the deploy function (default: the run's own).
        evaluate: η of a policy on held-out balls (the study's validation strokes), called for
            the pre-trained policy and after every round.
        progress: called with (strokes done, strokes) after every round.

    Returns:
        The learning curve and the final policy's folder.
    """
    strokes = check_integer(strokes, "strokes")
    stroke_batch = check_integer(stroke_batch, "stroke_batch")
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
    rounds = [OnlineRound(0, None, None, evaluate(policy) if evaluate else None, current)]
    logs: list[StrokeLog] = []
    done = 0
    for k, tune_seed in enumerate(tune_seeds, start=1):
        n = min(stroke_batch, strokes - done)
        explorer = ExploringPolicy(policy, config.exploration_noise, explore_rng)
        batch, _ = world.play(explorer, n, world_rng, first_id=done)
        logs.append(batch)
        done += n
        log = StrokeLog.concatenate(logs)
        write_strokes(out_dir / _STROKES, log)
        current = out_dir / "rounds" / f"{k:02d}"
        finetune(run_dir, log, current, config=config, seed=tune_seed, params=params)
        policy = DrlPolicy.load(current, params=params)
        rounds.append(
            OnlineRound(
                strokes=done,
                batch_success=float(np.mean(batch.success)),
                batch_reward=float(np.mean(reward_from_log(batch))),
                eta=evaluate(policy) if evaluate else None,
                run_dir=current,
            )
        )
        _write_curve(out_dir / _CURVE, rounds)
        if progress is not None:
            progress(done, strokes)
    return OnlineResult(rounds=tuple(rounds), run_dir=current, log=StrokeLog.concatenate(logs))
