"""Flight against the reference vectors (scipy DOP853, rtol 1e-10) and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.physics import BallParams, FlightStatus, fly, integrate

ODE_TOL = 1e-6
FINE_DT = 0.001  # RK4 error at 1 ms is ~1e-11 m: far below the vectors' 1e-6 tolerance.


def test_flight_cases(vectors: dict) -> None:
    params = BallParams()
    for case in vectors["flight"]:
        res = fly(case["p0"], case["v0"], case["w"], params, dt=FINE_DT, stop_on_table=True)
        land = case["landing_on_plane_z_eq_r"]
        assert res.status[0] == FlightStatus.LANDED, case["id"]
        assert res.t[0] == pytest.approx(land["t"], abs=ODE_TOL), case["id"]
        np.testing.assert_allclose(res.p[0], land["p"], atol=ODE_TOL, err_msg=case["id"])
        np.testing.assert_allclose(res.v[0], land["v"], atol=ODE_TOL, err_msg=case["id"])
        if case["net_crossings"]:
            first = case["net_crossings"][0]
            assert res.net_crossed[0]
            assert res.net_t[0] == pytest.approx(first["t"], abs=ODE_TOL)
            np.testing.assert_allclose(res.net_p[0], first["p"], atol=ODE_TOL)
        p1, v1 = integrate(case["p0"], case["v0"], case["w"], 0.1, params, dt=FINE_DT)
        np.testing.assert_allclose(p1, case["state_t0p1"]["p"], atol=ODE_TOL)
        np.testing.assert_allclose(v1, case["state_t0p1"]["v"], atol=ODE_TOL)


def test_gravity_only_closed_form(vectors: dict) -> None:
    case = vectors["flight_gravity_only"]
    params = BallParams(C_d=0.0, C_m=0.0)
    res = fly(case["p0"], case["v0"], case["w"], params, dt=0.008, stop_on_table=True)
    # With k_d = k_m = 0, RK4 is exact on the parabola and the root find on it too.
    assert res.t[0] == pytest.approx(case["t_land"], abs=1e-9)
    np.testing.assert_allclose(res.p[0], case["p_land"], atol=1e-9)
