"""The world file: round trip, the shipped model-error world, and errors named by their path."""

from __future__ import annotations

import json

import pytest

from spinback.physics import BallParams
from spinback.reality import RealityConfig
from spinback.reality.world_file import (
    DEFAULT_WORLD,
    default_world,
    load_world,
    save_world,
    world_from_dict,
    world_to_dict,
)


@pytest.mark.parametrize("config", [RealityConfig(), default_world()], ids=["plain", "default"])
def test_round_trip(config, tmp_path) -> None:
    path = tmp_path / "world.json"
    save_world(config, path)
    assert load_world(path) == config
    assert world_from_dict(json.loads(path.read_text())) == config
    assert world_to_dict(load_world(path)) == json.loads(path.read_text())


def test_the_shipped_world_differs_from_the_planner_in_form() -> None:
    world = default_world()
    planner = BallParams()
    assert world.ball.aero == "spin_ratio" != planner.aero
    assert world.ball.e_n_slope > 0 and world.racket.e_r_slope > 0
    assert world.ball.k_w != planner.k_w and world.ball.k_v != planner.k_v
    assert not world.camera.calibrated
    assert world.camera.rate_hz == 200.0 and world.camera.drop_prob > 0
    assert world.camera.latency > 0 and 0 < world.serving.deepmind_share < 1


def test_missing_sections_keep_the_defaults() -> None:
    config = world_from_dict({"camera": {"rate_hz": 100.0}})
    assert config.camera.rate_hz == 100.0 and config.ball == RealityConfig().ball


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([], "must hold a JSON object"),
        ({"wind": 1}, r"world: unknown field\(s\): wind"),
        ({"camera": {"fps": 200}}, r"world\.camera: unknown CameraConfig field\(s\): fps"),
        ({"camera": {"drop_prob": 1.5}}, r"world\.camera: .*drop_prob"),
        ({"camera": {"rotation_deg": [40, 0, 0]}}, r"world\.camera: .*rotation_deg"),
        ({"ball": {"e_n": 2.0}}, r"world\.ball: .*e_n"),
        ({"ball": {"aero": "wind"}}, r"world\.ball: .*aero"),
        ({"racket": {"e_r_slope": 0.5}}, r"world\.racket: .*e_r_slope"),
        ({"serving": {"deepmind_share": 2}}, r"world\.serving: .*deepmind_share"),
        ({"serving": {"presets": [{"name": "x"}]}}, r"world\.serving\.presets\[0\]"),
        ({"serving": {"launch": {"y_hti": 1.5}}}, r"world\.serving\.launch: unknown"),
        ({"robot": "fast"}, r"world\.robot must be a JSON object"),
        ({"target_mode": "anywhere"}, r"world: .*target_mode"),
    ],
)
def test_validation_errors_name_the_field(data, message) -> None:
    with pytest.raises(ValueError, match=message):
        world_from_dict(data)


def test_a_bad_file_is_named(tmp_path) -> None:
    path = tmp_path / "w.json"
    path.write_text('{"camera": {"fps": 1}}')
    with pytest.raises(ValueError, match=r"w\.json: world\.camera"):
        load_world(path)
    assert DEFAULT_WORLD.is_file()
