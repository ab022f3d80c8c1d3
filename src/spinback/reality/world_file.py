"""The stand-in world as one JSON file: what a lab (or a test) writes to describe its world.

The file is a JSON object with the sections of :class:`~spinback.reality.world.RealityConfig`::

    {
      "ball":    {BallParams fields: the world's flight, table and racket at rest},
      "serving": {"mode", "presets": [{SpinPreset fields}, ...], "mix", "deepmind_share",
                  "deepmind_path", "launch": {ServeConfig fields}},
      "camera":  {CameraConfig fields: rate, frames, noise, drops, latency, extrinsics},
      "robot":   {RobotConfig fields: execution errors},
      "racket":  {RacketConfig fields: the rubber's speed-dependent restitution},
      "reward":  {RewardConfig fields},
      "target_mode", "target", "net_height", "target_x_range", ...: the targets
    }

A missing section or field keeps its default; an unknown one is refused by its path
(``world.camera: unknown CameraConfig field(s): fps``), and every value is checked by the class
that holds it, the message prefixed with the section. JSON lists become the tuples the classes
hold. :data:`DEFAULT_WORLD` is the shipped world of ``spinback realworld``: its model differs
from the planner's in form (fixtures/PROVENANCE.md says where each number comes from).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from spinback._util.io import atomic_write_text, read_json
from spinback.env.reward import RewardConfig
from spinback.env.serve import ServeConfig
from spinback.physics import BallParams
from spinback.reality.racket import RacketConfig
from spinback.reality.robot import CameraConfig, RobotConfig
from spinback.reality.serving import ServingConfig, SpinPreset
from spinback.reality.world import RealityConfig

__all__ = [
    "DEFAULT_WORLD",
    "default_world",
    "load_world",
    "save_world",
    "world_from_dict",
    "world_to_dict",
]

#: The shipped model-error world (``spinback realworld``'s default ``--world``).
DEFAULT_WORLD = Path(__file__).parent / "fixtures" / "model_error_world.json"

#: Sections holding a plain dataclass of numbers and tuples.
_PLAIN = {
    "camera": CameraConfig,
    "robot": RobotConfig,
    "racket": RacketConfig,
    "reward": RewardConfig,
}


def _tuples(value: Any) -> Any:
    """JSON lists as tuples, nested lists too (the classes hold tuples)."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def _build(cls: type, data: Any, where: str) -> Any:
    """``cls(**data)`` with lists as tuples; errors name ``where``."""
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a JSON object, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(str(k) for k in set(data) - known)
    if unknown:
        raise ValueError(f"{where}: unknown {cls.__name__} field(s): {', '.join(unknown)}")
    try:
        return cls(**{k: _tuples(v) for k, v in data.items()})
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from exc


def _serving(data: Any) -> ServingConfig:
    if not isinstance(data, dict):
        raise ValueError(f"world.serving must be a JSON object, got {type(data).__name__}")
    fields = dict(data)
    if "presets" in fields:
        presets = fields["presets"]
        if not isinstance(presets, list):
            raise ValueError("world.serving.presets must be a list of presets")
        fields["presets"] = tuple(
            _build(SpinPreset, p, f"world.serving.presets[{i}]") for i, p in enumerate(presets)
        )
    if "launch" in fields:
        fields["launch"] = _build(ServeConfig, fields["launch"], "world.serving.launch")
    return _build(ServingConfig, fields, "world.serving")


def world_from_dict(data: Any) -> RealityConfig:
    """The :class:`RealityConfig` of a parsed world file (module docstring).

    Raises:
        ValueError: not an object, an unknown section or field (named by its path), or a value
            its class refuses (the message names the section).
    """
    if not isinstance(data, dict):
        raise ValueError(f"a world file must hold a JSON object, got {type(data).__name__}")
    fields: dict[str, Any] = {}
    top = {f.name for f in dataclasses.fields(RealityConfig)}
    unknown = sorted(str(k) for k in set(data) - top)
    if unknown:
        raise ValueError(f"world: unknown field(s): {', '.join(unknown)}")
    for key, value in data.items():
        if key == "ball":
            try:
                fields[key] = BallParams.from_dict(value)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"world.ball: {exc}") from exc
        elif key == "serving":
            fields[key] = _serving(value)
        elif key in _PLAIN:
            fields[key] = _build(_PLAIN[key], value, f"world.{key}")
        else:
            fields[key] = _tuples(value)
    try:
        return RealityConfig(**fields)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"world: {exc}") from exc


def world_to_dict(config: RealityConfig) -> dict[str, Any]:
    """JSON-ready: every section and field of ``config`` (``world_from_dict`` inverts it)."""
    if not isinstance(config, RealityConfig):
        raise ValueError(f"config must be a RealityConfig, got {config!r}")
    out = json.loads(json.dumps(dataclasses.asdict(config)))
    out["ball"] = config.ball.to_dict()
    return out


def load_world(path: str | Path) -> RealityConfig:
    """The world described by a JSON file (module docstring); errors name the file."""
    path = Path(path)
    try:
        return world_from_dict(read_json(path))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def save_world(config: RealityConfig, path: str | Path) -> None:
    """Write ``config`` as a world file, atomically."""
    atomic_write_text(Path(path), json.dumps(world_to_dict(config), indent=2) + "\n")


def default_world() -> RealityConfig:
    """The shipped model-error world (:data:`DEFAULT_WORLD`)."""
    return load_world(DEFAULT_WORLD)
