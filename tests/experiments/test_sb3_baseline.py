"""The Stable-Baselines3 TD3 baseline: a tiny run end to end through ``spinback sb3``, scored
as ``sb3-td3`` on exactly the study's test balls, resumed without training again."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("stable_baselines3", reason="the [baselines] extra is not installed")

from spinback.cli.main import app
from spinback.control.types import StrokeDecision, StrokeRequest
from spinback.env.episode import TaskConfig, sample_tasks
from spinback.experiments.evaluate import evaluate_policy, evaluation_rng, make_policy
from spinback.experiments.sb3_baseline import Sb3Config, Sb3Policy, td3_settings
from spinback.physics import BallParams
from tests.cli.test_evaluate import KEYS
from tests.tiny import TINY_TRAIN

GROUP = "300-1-1-3"


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sb3")
    cfg = tmp / "train.json"
    cfg.write_text(json.dumps(TINY_TRAIN))
    out = tmp / "run"
    args = ["sb3", "--out", str(out), "--groups", GROUP, "--episodes", "200"]
    args += ["--test-episodes", "50", "--seed", "2", "--train-config", str(cfg)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return out, args


def test_the_run_writes_an_sb3_td3_results_object_and_a_table(baseline) -> None:
    out, _ = baseline
    data = json.loads((out / "results.json").read_text())
    (row,) = data["results"]
    assert set(row) == KEYS and row["policy"] == "sb3-td3" and row["group"] == GROUP
    assert row["episodes"] == 50 and row["seed"] == 2
    assert sum(row["failures"].values()) == round(50 * (1 - row["eta"]))
    td3 = data["run"]["td3"][GROUP]
    assert td3["total_timesteps"] == 200 and td3["n_envs"] == TINY_TRAIN["episodes_per_batch"]
    evaluation = json.loads((out / "groups" / GROUP / "evaluation.json").read_text())
    assert evaluation["training"]["episodes_trained"] == 200
    report = (out / "report.md").read_text()
    assert f"| {GROUP} | {100 * row['eta']:.1f} % |" in report


@dataclass
class _Recorder:
    """A policy that remembers the balls it was asked to stroke."""

    inner: object
    seen: list[np.ndarray] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.inner.name

    def decide(self, request: StrokeRequest) -> StrokeDecision:
        self.seen.append(request.positions.copy())
        return self.inner.decide(request)


def test_it_is_scored_on_the_studys_test_balls(baseline) -> None:
    out, _ = baseline
    params = BallParams()
    policy = _Recorder(Sb3Policy.load(out / "groups" / GROUP / "model.zip", GROUP, params))
    oracle = _Recorder(make_policy("oracle", GROUP, params))
    ours = evaluate_policy(policy, GROUP, episodes=50, seed=2, params=params)
    evaluate_policy(oracle, GROUP, episodes=50, seed=2, params=params)
    np.testing.assert_array_equal(policy.seen[0], oracle.seen[0])
    balls = sample_tasks(50, TaskConfig(group=GROUP), evaluation_rng(2), params)
    np.testing.assert_array_equal(policy.seen[0], balls.positions)
    stored = json.loads((out / "results.json").read_text())["results"][0]
    assert ours.results == stored  # the saved model strokes those balls the same way


def test_a_finished_run_resumes_without_training(baseline) -> None:
    out, args = baseline
    model = out / "groups" / GROUP / "model.zip"
    before = model.stat().st_mtime_ns
    stored = json.loads((out / "results.json").read_text())["results"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert model.stat().st_mtime_ns == before
    assert json.loads((out / "results.json").read_text())["results"] == stored


def test_the_budget_is_the_drl_learners() -> None:
    config = Sb3Config(groups=(GROUP,), episodes=1000, train_overrides=TINY_TRAIN)
    train = config.study().train_config(GROUP)
    settings = td3_settings(config, GROUP)
    assert settings["total_timesteps"] == train.episodes == 1000
    assert settings["gradient_steps"] * settings["total_timesteps"] // settings["n_envs"] == (
        train.updates_per_batch * train.episodes // train.episodes_per_batch
    )
    assert settings["learning_starts"] == train.warmup_episodes
    odd = td3_settings(Sb3Config(groups=(GROUP,), episodes=250, train_overrides=TINY_TRAIN), GROUP)
    assert odd["total_timesteps"] == 300  # whole VecEnv steps of 100 balls


def test_the_policy_refuses_a_streaming_window(baseline) -> None:
    out, _ = baseline
    params = BallParams()
    policy = Sb3Policy.load(out / "groups" / GROUP / "model.zip", GROUP, params)
    with pytest.raises(ValueError, match="paper's window"):
        evaluate_policy(policy, GROUP, episodes=5, seed=0, params=params, lead=0.15)


def test_reproduce_with_sb3_adds_the_column_on_the_same_test_balls(baseline, tmp_path) -> None:
    """``reproduce --with-sb3`` scores the same model as ``spinback sb3`` of the same seed and
    budget: its row equals the baseline command's, beside the study's own policies."""
    out, _ = baseline
    cfg = tmp_path / "train.json"
    cfg.write_text(json.dumps(TINY_TRAIN))
    study = tmp_path / "study"
    args = ["reproduce", "--out", str(study), "--groups", GROUP, "--episodes", "200"]
    args += ["--test-episodes", "50", "--seed", "2", "--train-config", str(cfg)]
    args += ["--with-sb3", "--no-paper-setup", "--no-streaming"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    data = json.loads((study / "results.json").read_text())
    rows = {r["policy"]: r for r in data["results"]}
    assert {"drl", "traditional", "fit", "oracle", "sb3-td3"} <= set(rows)
    (alone,) = json.loads((out / "results.json").read_text())["results"]
    for key in ("eta", "landing_error_median_all_m", "failures"):
        assert rows["sb3-td3"][key] == alone[key], key
    assert "sb3-td3" in (study / "report.md").read_text()
