"""The online fine-tuning loop in the stand-in world: it plays, logs, fine-trains and records the
learning curve; the exploring policy's noise; bad settings."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator

import numpy as np
import pytest

from spinback.experiments.online import ExploringPolicy, finetune_online
from spinback.learning.nets import torch_threads
from spinback.learning.policy import DrlPolicy
from spinback.learning.train import train
from spinback.reality import CameraConfig, RealityConfig, RealWorld, read_strokes
from tests.learning.test_finetune import SMALL, TINY


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    # Two torch threads spin-wait badly on shared cores (as in tests/learning).
    with torch_threads(1):
        yield


def _world() -> RealWorld:
    """The stand-in world with a camera at the training's frame interval (125 Hz = 8 ms)."""
    return RealWorld(RealityConfig(camera=CameraConfig(rate_hz=125.0)))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pretrained") / "run"
    train(TINY, out)
    return out


def test_online_loop_plays_logs_and_records_the_curve(run, tmp_path) -> None:
    world = _world()
    seen = []

    def evaluate(policy: DrlPolicy) -> float:
        seen.append(policy)
        _, result = world.play(policy, 30, np.random.default_rng(9))
        return result.eta

    out = tmp_path / "online"
    result = finetune_online(
        run, world, 25, out, stroke_batch=10, config=SMALL, seed=5, evaluate=evaluate
    )
    assert [r.strokes for r in result.rounds] == [0, 10, 20, 25]
    assert len(seen) == 4 and all(r.eta is not None for r in result.rounds)
    assert result.rounds[0].batch_success is None and result.rounds[0].run_dir == run
    log = read_strokes(out / "strokes.csv")
    assert len(log) == 25 and log.has_spin.all()
    np.testing.assert_array_equal(log.stroke, np.arange(25))
    np.testing.assert_array_equal(log.positions, result.log.positions)
    rows = list(csv.DictReader((out / "learning_curve.csv").read_text().splitlines()))
    assert [int(r["strokes"]) for r in rows] == [0, 10, 20, 25]
    assert [float(r["eta"]) for r in rows] == pytest.approx([r.eta for r in result.rounds])
    assert rows[0]["batch_success"] == "" and rows[-1]["run_dir"] == "03"
    assert result.run_dir == out / "rounds" / "03"
    # The last round's policy is the pre-trained run fine-tuned on all 25 strokes.
    info = json.loads((result.run_dir / "finetune.json").read_text())
    assert info["result"]["strokes"] == 25 and info["stroke_ids"] == [0, 24]
    assert info["source_run"] == str(run)
    for r in result.rounds[1:]:
        DrlPolicy.load(r.run_dir)


def test_racket_stage_calibrates_then_the_actor_trains_on_the_strokes_after(run, tmp_path) -> None:
    from spinback.reality import RacketFitConfig

    world = _world()
    out = tmp_path / "online"
    result = finetune_online(
        run,
        world,
        30,
        out,
        stroke_batch=10,
        config=SMALL,
        seed=5,
        racket_strokes=20,
        racket_fit=RacketFitConfig(min_strokes=5),
    )
    stages = [r.stage for r in result.rounds]
    assert stages == ["pretrained", "racket", "racket", "actor"]
    base = result.rounds[0].params
    # Each racket round is the pre-trained actor with the racket calibrated on all strokes so
    # far; only the racket coefficients move.
    for k, r in enumerate(result.rounds[1:3], start=1):
        assert r.run_dir == run and r.racket is not None and r.racket.strokes <= 10 * k
        assert r.params == r.racket.params != base
        assert r.params.replace(e_r=base.e_r, k_v=base.k_v, k_w=base.k_w) == base
        saved = json.loads((out / "racket" / f"{k:02d}.json").read_text())
        assert saved["params"] == r.params.to_dict()
    # The actor round keeps the last racket and fine-tunes on the strokes after the stage.
    last = result.rounds[-1]
    assert last.params == result.rounds[2].params == result.params
    assert result.racket is result.rounds[2].racket
    info = json.loads((last.run_dir / "finetune.json").read_text())
    assert info["result"]["strokes"] == 10 and info["stroke_ids"] == [20, 29]
    assert DrlPolicy.load(last.run_dir, params=last.params).params == last.params
    rows = list(csv.DictReader((out / "learning_curve.csv").read_text().splitlines()))
    assert [r["stage"] for r in rows] == stages


def test_exploring_policy_adds_clipped_noise(run) -> None:
    world = _world()
    request = world.request(world.serve(40, np.random.default_rng(4)))
    policy = DrlPolicy.load(run)
    greedy = policy.decide(request)
    still = ExploringPolicy(policy, 0.0, np.random.default_rng(0)).decide(request)
    np.testing.assert_allclose(still.spin_estimate, greedy.spin_estimate, rtol=1e-12)
    noisy = ExploringPolicy(policy, 5.0, np.random.default_rng(0)).decide(request)
    assert np.abs(noisy.spin_estimate).max() == pytest.approx(policy.spin_bound)
    assert not np.allclose(noisy.spin_estimate, greedy.spin_estimate)
    # The hitting-plane state it reports carries the noisy spin it plays.
    np.testing.assert_array_equal(noisy.hit_estimate.w, noisy.spin_estimate)


def test_bad_settings(run, tmp_path) -> None:
    with pytest.raises(ValueError, match="strokes must be a positive integer"):
        finetune_online(run, _world(), 0, tmp_path / "x")
    with pytest.raises(ValueError, match="stroke_batch must be a positive integer"):
        finetune_online(run, _world(), 10, tmp_path / "x", stroke_batch=0)
    with pytest.raises(ValueError, match="world must be a RealWorld"):
        finetune_online(run, object(), 10, tmp_path / "x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        finetune_online(run, _world(), 10, tmp_path / "x", seed=-1)
    assert not (tmp_path / "x").exists()
