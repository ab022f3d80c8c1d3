"""The stand-in world's serving robot: spin presets, and a replay of real DeepMind ball states.

Two ways to serve (:class:`ServingConfig.mode`):

* **Presets** (``"topspin"``, ``"backspin"``, ``"sidespin"``, ``"mixed"``): a serving robot with
  a spin setting. Each shot's spin is a :class:`SpinPreset`: its magnitude is log-normal with
  mean ``mean`` (80 rad/s, the paper's average serve spin, §V-B) and a shot-to-shot spread,
  clipped at ``w_max`` (300 rad/s); its axis scatters around the preset's axis by
  ``axis_scatter_deg`` (RMS angle) and, for sidespin, flips sign with ``flip_prob``. Axes are
  in the world frame for a ball travelling toward +y (docs/physics.md §0): topspin is ω_x < 0,
  backspin ω_x > 0, sidespin about ±z. ``"mixed"`` picks one of the presets per shot with the
  weights ``mix``, once per ball before any redraw, so that rejecting invalid serves does not
  tilt the mix. The launch point, v_y and the aimed bounce point come from the environment's
  targeted generator (:mod:`spinback.env.serve`, its :class:`~spinback.env.ServeConfig` boxes);
  (v_x, v_z) are shot onto the bounce point through the *reality* physics
  (:func:`spinback.control.planner.shoot`) and every serve is validated by the environment's
  rules (:func:`spinback.env.replay_serves`). An invalid serve keeps its spin and redraws its
  launch, so that validity does not bias the spin distribution; only a spin that no launch
  made valid in 10 tries is redrawn too (about 1 ball in 1,000, strong backspin).
* **DeepMind replay** (``"deepmind"``): real ball states recorded just after a human or robot
  hit (google-deepmind/competitive_robot_table_tennis, CC-BY 4.0, D'Ambrosio et al., ICRA
  2025). They travel toward −y in DeepMind's frame; :func:`spinback.data.read_deepmind_states`
  turns them 180° about z (docs/physics.md §0: x, y, ω_x, ω_y change sign) so that they become
  incoming balls. Each is flown with the reality physics and **kept only if it makes a valid
  serve** by the environment's rules; the serves of one call are drawn from the kept ones
  (without replacement while there are enough). The rally states are used, not DeepMind's
  ``serves.json``: real serves bounce first on the server's own half, which the environment's
  one-bounce rule (a serving machine's ball) rejects: none of the 2,704 is valid. Of the rally
  states about two in three are (shipped subset: the first 1,000 records of ``rallies.json``,
  :data:`DEEPMIND_RALLIES`). Their spin is real spin, mostly topspin, |ω| ≈ 60 rad/s on average.

Every draw takes a :class:`numpy.random.Generator`; same generator state, same serves.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from spinback._util.checks import check_numbers
from spinback.control.planner import shoot
from spinback.control.types import HitState
from spinback.data import read_deepmind_states
from spinback.env.serve import (
    NoValidServeError,
    ServeBatch,
    ServeConfig,
    _candidates,
    no_valid_serve,
    replay_serves,
)
from spinback.physics import BallParams

__all__ = [
    "BACKSPIN",
    "DEEPMIND_RALLIES",
    "PRESET_MODES",
    "SERVE_MODES",
    "SIDESPIN",
    "TOPSPIN",
    "ServingConfig",
    "SpinPreset",
    "deepmind_pool",
    "draw_spins",
    "serve_balls",
    "tilt",
]

FloatArray = NDArray[np.float64]

#: The first 1,000 records of DeepMind's ``rallies.json`` (their frame; CC-BY 4.0, attribution
#: and licence in the same folder).
DEEPMIND_RALLIES = Path(__file__).parent / "fixtures" / "deepmind_rallies_1000.json"

ServeMode = Literal["topspin", "backspin", "sidespin", "mixed", "deepmind"]
#: The serving modes of :class:`ServingConfig`.
SERVE_MODES: tuple[str, ...] = ("topspin", "backspin", "sidespin", "mixed", "deepmind")
#: The modes that use spin presets.
PRESET_MODES: tuple[str, ...] = ("topspin", "backspin", "sidespin", "mixed")


def _unit(vec: tuple[float, float, float], name: str) -> tuple[float, float, float]:
    a = np.asarray(vec, dtype=np.float64)
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if a.shape != (3,) or not np.all(np.isfinite(a)) or norm == 0.0:
        raise ValueError(f"{name} must be a non-zero finite 3-vector, got {vec!r}")
    return tuple(float(x) for x in a / norm)  # type: ignore[return-value]


@dataclass(frozen=True)
class SpinPreset:
    """One spin setting of the serving robot (world frame, ball travelling toward +y).

    Attributes:
        name: the preset's name (``"topspin"``, ...).
        axis: (3,) the mean spin direction; normalised on construction.
        mean: rad/s, mean spin magnitude |ω| of the shots (before the clip at ``w_max``).
        spread: standard deviation of ln|ω| (shot-to-shot scatter of the magnitude).
        axis_scatter_deg: degrees, RMS angle between a shot's spin axis and ``axis``.
        flip_prob: probability that a shot's axis is reversed (sidespin either way).
        w_max: rad/s, largest |ω| the robot serves; larger draws are clipped to it.
    """

    name: str
    axis: tuple[float, float, float]
    mean: float = 80.0
    spread: float = 0.5
    axis_scatter_deg: float = 15.0
    flip_prob: float = 0.0
    w_max: float = 300.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", _unit(self.axis, f"SpinPreset({self.name!r}).axis"))
        check_numbers(self, ("mean", "spread", "axis_scatter_deg", "flip_prob", "w_max"))
        if self.mean <= 0 or self.w_max < self.mean:
            raise ValueError(
                f"SpinPreset needs 0 < mean ≤ w_max, got mean={self.mean!r}, w_max={self.w_max!r}"
            )
        if self.flip_prob > 1:
            raise ValueError(f"SpinPreset.flip_prob must lie in [0, 1], got {self.flip_prob!r}")
        if self.axis_scatter_deg >= 60:
            raise ValueError(
                f"SpinPreset.axis_scatter_deg must be below 60°, got {self.axis_scatter_deg!r}"
            )


#: Topspin for a ball travelling toward +y: ω_x < 0 (docs/physics.md §0).
TOPSPIN = SpinPreset("topspin", (-1.0, 0.0, 0.0))
#: Backspin: ω_x > 0.
BACKSPIN = SpinPreset("backspin", (1.0, 0.0, 0.0))
#: Sidespin about the vertical axis, either way (half the shots each).
SIDESPIN = SpinPreset("sidespin", (0.0, 0.0, 1.0), flip_prob=0.5)


@dataclass(frozen=True)
class ServingConfig:
    """How the stand-in world serves.

    Attributes:
        mode: one of :data:`SERVE_MODES` (module docstring).
        presets: the spin presets, in the order of ``mix``; a single-preset mode uses the one
            of that name.
        mix: weights of the presets in ``"mixed"`` mode (normalised).
        launch: the environment's serve generator boxes (launch point, v_y, bounce point) and
            validity rules (hitting plane, reach, Table 1's velocity box, flight step).
        deepmind_path: the DeepMind ball-state JSON replayed in ``"deepmind"`` mode (their frame,
            e.g. the full ``rallies.json``); None for the shipped :data:`DEEPMIND_RALLIES`.
        deepmind_share: in a preset mode, the probability that a serve is instead a replayed
            DeepMind state (0: presets only, the default; 1 is ``"deepmind"`` mode).
    """

    mode: ServeMode = "mixed"
    presets: tuple[SpinPreset, ...] = (TOPSPIN, BACKSPIN, SIDESPIN)
    mix: tuple[float, ...] = (1.0, 1.0, 1.0)
    launch: ServeConfig = field(default_factory=ServeConfig)
    deepmind_path: str | None = None
    deepmind_share: float = 0.0

    def __post_init__(self) -> None:
        share = self.deepmind_share
        if isinstance(share, bool) or not isinstance(share, int | float) or not 0 <= share <= 1:
            raise ValueError(f"ServingConfig.deepmind_share must lie in [0, 1], got {share!r}")
        if self.mode not in SERVE_MODES:
            raise ValueError(
                f"ServingConfig.mode must be one of {', '.join(SERVE_MODES)}, got {self.mode!r}"
            )
        if not self.presets or not all(isinstance(p, SpinPreset) for p in self.presets):
            raise ValueError("ServingConfig.presets must be a non-empty tuple of SpinPreset")
        names = [p.name for p in self.presets]
        if len(set(names)) != len(names):
            raise ValueError(f"ServingConfig.presets have repeated names: {names}")
        mix = tuple(float(x) for x in self.mix)
        if (
            len(mix) != len(self.presets)
            or not all(math.isfinite(x) and x >= 0 for x in mix)
            or sum(mix) <= 0
        ):
            raise ValueError(
                f"ServingConfig.mix must be {len(self.presets)} non-negative weights with a "
                f"positive sum, got {self.mix!r}"
            )
        object.__setattr__(self, "mix", mix)
        if self.mode in ("topspin", "backspin", "sidespin") and self.mode not in names:
            raise ValueError(f"ServingConfig.mode {self.mode!r} names no preset (have {names})")
        if not isinstance(self.launch, ServeConfig):
            raise ValueError(f"ServingConfig.launch must be a ServeConfig, got {self.launch!r}")

    def preset(self, name: str) -> SpinPreset:
        """The preset called ``name``."""
        for p in self.presets:
            if p.name == name:
                return p
        raise ValueError(f"no spin preset {name!r}; have {[p.name for p in self.presets]}")


def tilt(vectors: FloatArray, rms_angle: float, rng: np.random.Generator) -> FloatArray:
    """Unit vectors turned by a random small angle in a random direction.

    The turn is a tangent vector t = (θ/√2)(ξ₁e₁ + ξ₂e₂), ξ ~ N(0, I₂), with (e₁, e₂) an
    orthonormal basis perpendicular to each vector: the result is cos‖t‖ n + sin‖t‖ t/‖t‖, so
    the angle ‖t‖ is Rayleigh distributed with RMS ``rms_angle`` and the direction is uniform.
    Draws 2 standard normals per vector (in row order).

    Args:
        vectors: (N, 3) unit vectors.
        rms_angle: rad, the RMS angle of the turn, ≥ 0.
        rng: the generator.

    Returns:
        (N, 3) unit vectors.
    """
    n = np.asarray(vectors, dtype=np.float64)
    if n.ndim != 2 or n.shape[1] != 3:
        raise ValueError(f"vectors must be (N, 3), got shape {n.shape}")
    if not (math.isfinite(rms_angle) and rms_angle >= 0):
        raise ValueError(f"rms_angle must be finite and ≥ 0, got {rms_angle!r}")
    xi = rng.standard_normal((n.shape[0], 2))
    # A helper axis far from each vector: the coordinate axis of its smallest component.
    helper = np.zeros_like(n)
    helper[np.arange(n.shape[0]), np.argmin(np.abs(n), axis=1)] = 1.0
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    t = (rms_angle / math.sqrt(2.0)) * (xi[:, :1] * e1 + xi[:, 1:] * e2)
    angle = np.linalg.norm(t, axis=1, keepdims=True)
    direction = np.divide(t, angle, out=np.zeros_like(t), where=angle > 0)
    out = np.cos(angle) * n + np.sin(angle) * direction
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def draw_spins(n: int, preset: SpinPreset, rng: np.random.Generator) -> FloatArray:
    """N serve spins of one preset (module docstring), (N, 3) rad/s.

    Random numbers, in order: 2N normals for the axis scatter, N uniforms for the flips, N
    normals for the magnitudes.
    """
    axis = np.broadcast_to(np.asarray(preset.axis), (n, 3))
    direction = tilt(axis, math.radians(preset.axis_scatter_deg), rng)
    flip = rng.random(n) < preset.flip_prob
    direction[flip] *= -1.0
    # Log-normal with E|ω| = mean: ln|ω| ~ N(ln(mean) − s²/2, s²).
    s = preset.spread
    magnitude = np.exp(math.log(preset.mean) - 0.5 * s * s + s * rng.standard_normal(n))
    return direction * np.minimum(magnitude, preset.w_max)[:, None]


def _spins_of(
    kind: NDArray[np.intp], presets: list[SpinPreset], rng: np.random.Generator
) -> FloatArray:
    """Spins for balls whose preset is ``presets[kind[i]]``, drawn preset by preset."""
    spins = np.zeros((kind.size, 3))
    for j, preset in enumerate(presets):
        rows = np.flatnonzero(kind == j)
        if rows.size:
            spins[rows] = draw_spins(rows.size, preset, rng)
    return spins


#: Launch redraws for one spin before that ball's spin is redrawn too.
_SPIN_REDRAW_AFTER = 10


def _preset_serves(
    presets: list[SpinPreset],
    kind: NDArray[np.intp],
    config: ServingConfig,
    rng: np.random.Generator,
    params: BallParams,
) -> ServeBatch:
    """Valid serves of ball i spinning by ``presets[kind[i]]``.

    The spin is drawn once; while a serve is invalid its launch (point, v_y, bounce point) is
    redrawn, and after :data:`_SPIN_REDRAW_AFTER` rounds its spin too (a few extreme spins, e.g.
    near 300 rad/s of backspin, make no valid serve from the launch boxes).
    """
    launch = config.launch
    n = kind.size
    spins = _spins_of(kind, presets, rng)
    p0, v0 = np.zeros((n, 3)), np.zeros((n, 3))
    pending = np.arange(n)
    n_drawn = 0
    for round_ in range(launch.max_rounds):
        if pending.size == 0:
            break
        if round_ >= _SPIN_REDRAW_AFTER:
            spins[pending] = _spins_of(kind[pending], presets, rng)
        # The environment's targeted draw of launch point, v_y and bounce point (its spin
        # columns are unused: spin_range 0); the spin is this robot's.
        u = rng.random((pending.size, 9))
        p_c, v_guess, _, aim = _candidates(u, 0.0, launch, params.g, params.r)
        w_c = spins[pending]
        shot = shoot(p_c, v_guess, w_c, aim, params, dt=launch.dt)
        solved = shot.converged & np.all(np.isfinite(shot.v), axis=1)
        v_c = np.where(solved[:, None], shot.v, v_guess)
        n_drawn += pending.size
        rows = np.flatnonzero(solved)
        ok = np.zeros(pending.size, dtype=bool)
        if rows.size:
            kept = replay_serves(
                (p_c[rows], v_c[rows], w_c[rows]), params, launch, on_invalid="drop"
            )
            ok[rows[kept.index]] = True
        done = pending[ok]
        p0[done], v0[done] = p_c[ok], v_c[ok]
        pending = pending[~ok]
    if pending.size:
        raise NoValidServeError(
            no_valid_serve(n - pending.size, n, launch.max_rounds, n_drawn, params)
            + " (ServingConfig.launch)"
        )
    # One flight of the accepted states for the whole batch (the same flights as above).
    batch = replay_serves((p0, v0, spins), params, launch, on_invalid="raise")
    return dataclasses.replace(
        batch, acceptance_rate=(n / n_drawn) if n_drawn else 1.0, n_drawn=n_drawn
    )


@lru_cache(maxsize=8)
def _deepmind_pool(path: str, params: BallParams, launch: ServeConfig) -> ServeBatch:
    states = read_deepmind_states(path)
    return replay_serves(
        (states.positions, states.velocities, states.spins), params, launch, on_invalid="drop"
    )


def deepmind_pool(config: ServingConfig, params: BallParams) -> ServeBatch:
    """Every DeepMind state of ``config.deepmind_path`` that makes a valid serve (cached).

    ``index`` gives each kept serve's record position in the file; ``acceptance_rate`` the
    kept fraction. The batch is cached per (file, params, launch settings) and shared between
    calls: take subsets with :meth:`~spinback.env.ServeBatch.select`, do not modify it.

    Raises:
        ValueError: no state of the file makes a valid serve.
    """
    path = str(config.deepmind_path or DEEPMIND_RALLIES)
    pool = _deepmind_pool(path, params, config.launch)
    if len(pool) == 0:
        raise ValueError(f"{path}: none of its {pool.n_drawn} ball states makes a valid serve")
    return pool


def _interleave(drawn: ServeBatch, replayed: ServeBatch, is_replayed: NDArray) -> ServeBatch:
    """One batch of N serves: the replayed ones where ``is_replayed``, the drawn ones elsewhere
    (each in its order); the rates are the drawn batch's."""
    n = len(is_replayed)

    def mix(a: NDArray, b: NDArray) -> NDArray:
        out = np.empty((n, *a.shape[1:]), dtype=np.result_type(a, b))
        out[~is_replayed], out[is_replayed] = a, b
        return out

    hit = HitState(
        t=mix(drawn.hit.t, replayed.hit.t),
        p=mix(drawn.hit.p, replayed.hit.p),
        v=mix(drawn.hit.v, replayed.hit.v),
        w=mix(drawn.hit.w, replayed.hit.w),
    )
    return ServeBatch(
        p0=mix(drawn.p0, replayed.p0),
        v0=mix(drawn.v0, replayed.v0),
        w0=mix(drawn.w0, replayed.w0),
        hit=hit,
        bounce_t=mix(drawn.bounce_t, replayed.bounce_t),
        bounce_p=mix(drawn.bounce_p, replayed.bounce_p),
        bounce_v=mix(drawn.bounce_v, replayed.bounce_v),
        net_z=mix(drawn.net_z, replayed.net_z),
        y_hit=drawn.y_hit,
        acceptance_rate=drawn.acceptance_rate,
        n_drawn=drawn.n_drawn,
        index=mix(drawn.index, replayed.index),
    )


def _interleave_names(names: NDArray[np.str_], is_replayed: NDArray) -> NDArray[np.str_]:
    out = np.full(len(is_replayed), "deepmind", dtype=np.result_type(names, np.array("deepmind")))
    out[~is_replayed] = names
    return out


def serve_balls(
    n: int, config: ServingConfig, rng: np.random.Generator, params: BallParams
) -> tuple[ServeBatch, NDArray[np.str_]]:
    """N valid serves of the serving robot, and the spin type of each.

    Random numbers, in order: for ``"mixed"``, N uniforms choosing the presets; the N spins
    (:func:`draw_spins`, preset by preset); then per round 9 uniforms per ball still without a
    valid serve (and, from round :data:`_SPIN_REDRAW_AFTER` on, its new spin first). For
    ``"deepmind"``, one choice of N records from the valid pool. With ``deepmind_share`` > 0
    in a preset mode, first N uniforms choosing the replayed serves, then one choice of those
    from the pool, then the presets' draws for the others.

    Args:
        n: number of serves, ≥ 0.
        config: the serving settings.
        rng: the generator.
        params: the (reality) ball parameters the serves fly with.

    Returns:
        (serves, spin_type): a :class:`~spinback.env.ServeBatch` of N valid serves, and (N,)
        the preset name of each (``"deepmind"`` for a replayed state).
    """
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {rng!r}")
    n = int(n)
    if config.mode == "deepmind":
        pool = deepmind_pool(config, params)
        pick = rng.choice(len(pool), size=n, replace=n > len(pool))
        return pool.select(pick), np.full(n, "deepmind")
    if config.deepmind_share > 0:
        # The one-source path below keeps its draws when the share is 0 (same seed, same serves).
        replayed = rng.random(n) < config.deepmind_share
        k = int(replayed.sum())
        pool = deepmind_pool(config, params)
        pick = rng.choice(len(pool), size=k, replace=k > len(pool))
        recorded = pool.select(pick)
        served, names = serve_balls(
            n - k, dataclasses.replace(config, deepmind_share=0.0), rng, params
        )
        return _interleave(served, recorded, replayed), _interleave_names(names, replayed)
    if config.mode == "mixed":
        presets = list(config.presets)
        weights = np.asarray(config.mix) / sum(config.mix)
        kind = np.searchsorted(np.cumsum(weights)[:-1], rng.random(n), side="right")
    else:
        presets = [config.preset(config.mode)]
        kind = np.zeros(n, dtype=np.intp)
    serves = _preset_serves(presets, kind, config, rng, params)
    names = np.array([p.name for p in presets])
    return serves, names[kind] if n else np.array([], dtype=names.dtype)
