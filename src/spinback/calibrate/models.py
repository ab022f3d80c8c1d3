"""The candidate flight models a calibration chooses among, and fitting them in turn.

Each candidate is a member of the aerodynamic family of :class:`spinback.physics.BallParams`
(docs/physics.md §2) with the globals :func:`spinback.calibrate.calibrate` fits for it. They
are nested, each one the previous with more freedom, and :func:`calibrate_models` starts each
fit from the previous one's optimum (coefficients, and every recording's state and spin): a
richer model then starts where the simpler one ended (a richer fit started from Table 1 can
settle in a worse minimum than the simpler model's), and converges in fewer iterations.

Which one to use is decided by the error on recordings the fits did not see
(:func:`spinback.calibrate.select_model`), not by the fit's residual: every richer model fits
at least as well.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from spinback.calibrate.fit import NO_SATURATION, Calibration, CalibrationConfig, calibrate
from spinback.data import Trajectory
from spinback.physics import BallParams

__all__ = ["CANDIDATES", "DEFAULT_MODELS", "CandidateModel", "calibrate_models", "candidate"]


@dataclass(frozen=True)
class CandidateModel:
    """One flight model a calibration may choose.

    Attributes:
        name: what tables and ``--model`` call it.
        description: one line for tables.
        changes: BallParams fields set before the fit, on the base or on the previous
            candidate's optimum (the model, and starting values where it adds freedom).
        fit: the globals fitted (:data:`spinback.calibrate.GLOBALS` names).
        window: the calibration window (``CalibrationConfig.window``): ``"flight"`` models
            fit the free flights before the first bounce only, with the Magnus gain at its
            base value (free flight sees k_m·ω only) and the base's table rebound.
    """

    name: str
    description: str
    changes: Mapping[str, Any]
    fit: tuple[str, ...]
    window: Literal["bounce", "flight"] = "bounce"


#: The candidates, simplest first; each is the previous one with more freedom.
CANDIDATES: tuple[CandidateModel, ...] = (
    CandidateModel(
        "constant",
        "constant C_d and C_m (the paper's model)",
        {"aero": "constant"},
        ("k_d", "k_m", "e_n", "mu"),
    ),
    CandidateModel(
        "spin_drag",
        "C_D(Re, S) = C_d + C_d_re (Re/Re_ref − 1) + C_d_spin S; lift C_m S",
        {"aero": "spin_ratio", "S_0": NO_SATURATION},
        ("k_d", "k_m", "C_d_spin", "C_d_re", "e_n", "mu"),
    ),
    CandidateModel(
        "spin_ratio",
        "C_D(Re, S) as spin_drag; lift C_L(S) = C_m S/(1 + S/S_0), saturating",
        {"aero": "spin_ratio", "S_0": 3.0},
        ("k_d", "k_m", "1/S_0", "C_d_spin", "C_d_re", "e_n", "mu"),
    ),
    CandidateModel(
        "spin_ratio_en",
        "spin_ratio with the table restitution e_n(v_z) = e_n − e_n_slope |v_z|",
        {"aero": "spin_ratio"},
        ("k_d", "k_m", "1/S_0", "C_d_spin", "C_d_re", "e_n", "mu", "e_n_slope"),
    ),
    CandidateModel(
        "flight_drag",
        "constant C_d fitted to free flights only (k_m and the rebound: base values)",
        {"aero": "constant"},
        ("k_d",),
        "flight",
    ),
    CandidateModel(
        "flight_spin_drag",
        "C_D(Re, S) fitted to free flights only (k_m and the rebound: base values)",
        {"aero": "spin_ratio", "S_0": NO_SATURATION},
        ("k_d", "C_d_spin", "C_d_re"),
        "flight",
    ),
)


#: The candidates fitted unless others are named (``spin_ratio_en`` refines only the rebound
#: after the first bounce, which the first-bounce error cannot see: fit it with ``--model``).
DEFAULT_MODELS = ("constant", "spin_drag", "spin_ratio", "flight_drag", "flight_spin_drag")


def candidate(name: str) -> CandidateModel:
    """The candidate called ``name``.

    Raises:
        ValueError: no such candidate (the message lists them).
    """
    for model in CANDIDATES:
        if model.name == name:
            return model
    raise ValueError(f"unknown model {name!r}; the candidates are {[m.name for m in CANDIDATES]}")


def calibrate_models(
    trajectories: Sequence[Trajectory],
    base: BallParams | None = None,
    config: CalibrationConfig | None = None,
    names: Sequence[str] | None = None,
) -> dict[str, Calibration]:
    """Calibrate each candidate in turn, each started from the previous one's optimum.

    Args:
        trajectories: the recordings (world frame).
        base: the fixed coefficients and Table 1's starting values (Table 1 by default).
        config: settings; its ``fit`` is replaced by each candidate's.
        names: the candidates to fit, in :data:`CANDIDATES` order (:data:`DEFAULT_MODELS` by
            default). The ones between them are not fitted: each starts from the last one
            fitted with the same window.

    Returns:
        name → its calibration.
    """
    base = base or BallParams()
    config = config or CalibrationConfig()
    wanted = list(DEFAULT_MODELS) if names is None else list(names)
    for name in wanted:
        candidate(name)
    out: dict[str, Calibration] = {}
    # Each window's chain starts from the base: a free-flight fit keeps the base's k_m.
    start = {"bounce": base, "flight": base}
    previous: dict[str, Calibration | None] = {"bounce": None, "flight": None}
    for model in CANDIDATES:
        if model.name not in wanted:
            continue
        w = model.window
        params = dataclasses.replace(start[w], **model.changes)
        model_config = dataclasses.replace(config, fit=model.fit, window=w)
        cal = calibrate(trajectories, params, model_config, start=previous[w])
        out[model.name] = cal
        start[w], previous[w] = cal.params, cal
    return out
