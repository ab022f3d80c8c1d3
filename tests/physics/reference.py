"""An independent high-accuracy flight (scipy DOP853, rtol 1e-10) for tests to compare against."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from spinback.physics import BallParams, table_rebound


def _rhs(params: BallParams, w: np.ndarray):
    def f(_t: float, y: np.ndarray) -> np.ndarray:
        v = y[3:]
        a = -params.k_d * np.linalg.norm(v) * v + params.k_m * np.cross(w, v)
        a[2] -= params.g
        return np.concatenate([v, a])

    return f


def _event(fn, direction: float):
    fn.terminal = True
    fn.direction = direction
    return fn


def fly_reference(
    p0,
    v0,
    w,
    params: BallParams,
    *,
    y_stop: float | None = None,
    bounce: bool = False,
    t_max: float = 3.0,
) -> dict:
    """Fly one ball: to the first table-plane contact (bounce=False), or bouncing once on the
    table and on to the plane y = y_stop (bounce=True). Returns times and states of the events."""
    w = np.asarray(w, dtype=float)
    y = np.concatenate([p0, v0]).astype(float)
    r = params.r
    table = _event(lambda _t, s: s[2] - r, -1.0)
    out: dict = {}
    t0 = 0.0
    sol = solve_ivp(
        _rhs(params, w), (0.0, t_max), y, method="DOP853", rtol=1e-10, atol=1e-12, events=[table]
    )
    assert sol.t_events[0].size, "reference ball never reached the table"
    t_b, s_b = sol.t_events[0][0], sol.y_events[0][0]
    out["contact_t"], out["contact_p"], out["contact_v"] = t_b, s_b[:3], s_b[3:]
    if not bounce:
        return out
    v_out, w_out = table_rebound(s_b[3:], w, params)
    t0 = t_b
    plane = _event(lambda _t, s: s[1] - y_stop, 1.0)
    sol = solve_ivp(
        _rhs(params, w_out),
        (t0, t0 + t_max),
        np.concatenate([s_b[:3], v_out]),
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        events=[plane],
    )
    assert sol.t_events[0].size, "reference ball never reached the stop plane"
    s_h = sol.y_events[0][0]
    out["hit_t"], out["hit_p"], out["hit_v"], out["hit_w"] = (
        sol.t_events[0][0],
        s_h[:3],
        s_h[3:],
        w_out,
    )
    return out
