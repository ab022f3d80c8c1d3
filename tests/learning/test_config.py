"""TrainConfig: JSON round trip, rejection of unknown fields and bad values."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import json

import pytest

from spinback.learning.config import TrainConfig


def test_every_field_has_a_docstring() -> None:
    tree = ast.parse(inspect.getsource(TrainConfig))
    body = tree.body[0].body
    documented = {
        stmt.target.id
        for stmt, after in itertools.pairwise(body)
        if isinstance(stmt, ast.AnnAssign)
        and isinstance(after, ast.Expr)
        and isinstance(after.value, ast.Constant)
        and isinstance(after.value.value, str)
        and after.value.value.strip()
    }
    assert documented == {f.name for f in dataclasses.fields(TrainConfig)}


def test_round_trip_through_json(tmp_path) -> None:
    config = TrainConfig(group="300-2-2-5", seed=3, episodes=123, actor_hidden=(16, 8), lr=5e-4)
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    path = tmp_path / "config.json"
    config.save(path)
    assert TrainConfig.load(path) == config
    assert TrainConfig.load(path).actor_hidden == (16, 8)


def test_missing_fields_keep_defaults_and_ints_are_accepted_for_floats() -> None:
    config = TrainConfig.from_dict({"lr": 1, "episodes": 10})
    assert config.lr == 1.0 and isinstance(config.lr, float)
    assert config.batch_size == TrainConfig().batch_size


@pytest.mark.parametrize(
    ("data", "name"),
    [
        ({"learning_rate": 1e-3}, "learning_rate"),
        ({"seed": True}, "seed"),
        ({"seed": -1}, "seed"),
        ({"episodes": 0}, "episodes"),
        ({"episodes": 10.5}, "episodes"),
        ({"lr": "fast"}, "lr"),
        ({"lr": 0.0}, "lr"),
        ({"lr": float("nan")}, "lr"),
        ({"betas": [0.9, 1.0]}, "betas"),
        ({"actor_hidden": [64, 0]}, "actor_hidden"),
        ({"actor_hidden": 64}, "actor_hidden"),
        ({"planner": "straight"}, "planner"),
        ({"solver": "newton"}, "solver"),
        ({"target_mode": "moving"}, "target_mode"),
        ({"group": "100-1-1"}, "100-1-1"),
        ({"exploration_noise": -0.1}, "exploration_noise"),
        ({"policy_delay": 0}, "policy_delay"),
    ],
)
def test_bad_values_are_rejected_by_name(data: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        TrainConfig.from_dict(data)


def test_load_rejects_a_non_object_and_bad_json(tmp_path) -> None:
    path = tmp_path / "c.json"
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="JSON object"):
        TrainConfig.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        TrainConfig.load(path)


def test_spin_bound_scales_with_the_group() -> None:
    assert TrainConfig(group="100-0-0-0").spin_bound == pytest.approx(200.0)
    assert TrainConfig(group="300-1-1-3", spin_bound_factor=1.5).spin_bound == pytest.approx(450.0)
    assert TrainConfig(group="0-0-0-0").spin_bound > 0
