"""classify_return: the rules and precedence on hand-made flights, and on real return flights."""

from __future__ import annotations

import numpy as np
import pytest

from spinback.physics import (
    BallParams,
    Failure,
    FlightResult,
    FlightStatus,
    ReturnOutcome,
    classify_return,
    fly,
    racket_rebound,
)

PARAMS = BallParams()
R = PARAMS.r


def flights(rows: list[tuple[int, tuple[float, float, float], bool, float]]) -> FlightResult:
    """Hand-made flights: (status, end point, crossed y = 0, net-pass z) per ball."""
    n = len(rows)
    z3 = np.zeros((n, 3))
    return FlightResult(
        status=np.array([r[0] for r in rows], dtype=np.int8),
        t=np.ones(n),
        p=np.array([r[1] for r in rows], dtype=float),
        v=z3.copy(),
        w=z3.copy(),
        net_crossed=np.array([r[2] for r in rows]),
        net_t=np.full(n, 0.3),
        net_p=np.array([[0.0, 0.0, r[3]] for r in rows]),
        n_bounces=np.zeros(n, dtype=np.int32),
        bounce_t=np.zeros(n),
        bounce_p=z3.copy(),
        bounce_v=z3.copy(),
        bounce_w=z3.copy(),
        positions=np.zeros((n, 0, 3)),
        dt=0.008,
    )


LANDED, NET, TIMEOUT = FlightStatus.LANDED, FlightStatus.NET, FlightStatus.TIMEOUT

CASES = [
    # (status, end point, crossed, net z), hit_ok, expected failure
    ((LANDED, (0.0, -0.8, R), True, 0.3), True, Failure.NONE),
    ((LANDED, (0.7625, -1.37, R), True, 0.3), True, Failure.NONE),  # on the corner: lines are in
    ((LANDED, (0.1, -1e-9, R), True, 0.2), True, Failure.NONE),  # just past the net
    ((LANDED, (0.0, -1.4, R), True, 0.3), True, Failure.LONG),
    ((LANDED, (0.9, -0.5, R), True, 0.3), True, Failure.WIDE),
    ((LANDED, (-0.9, -0.5, R), True, 0.3), True, Failure.WIDE),
    ((LANDED, (0.9, -1.5, R), True, 0.3), True, Failure.LONG),  # beyond a corner: long first
    ((LANDED, (0.0, 0.5, R), False, 0.0), True, Failure.SHORT),  # own half
    ((LANDED, (0.0, 2.0, R), False, 0.0), True, Failure.SHORT),  # behind the robot
    ((LANDED, (0.0, 0.0, R), False, 0.0), True, Failure.SHORT),  # y = 0 is not the opponent's
    ((NET, (0.1, 0.0, 0.1), True, 0.1), True, Failure.NET),
    ((TIMEOUT, (0.0, -3.0, 2.0), True, 1.0), True, Failure.LONG),  # still flying past the net
    ((TIMEOUT, (0.0, 1.0, 2.0), False, 0.0), True, Failure.SHORT),
    ((LANDED, (0.0, -0.8, R), True, 0.3), False, Failure.NO_HIT),  # flight ignored
    ((NET, (0.0, 0.0, 0.1), True, 0.1), False, Failure.NO_HIT),
]


def test_rules_and_precedence() -> None:
    fl = flights([c[0] for c in CASES])
    hit_ok = np.array([c[1] for c in CASES])
    out = classify_return(fl, hit_ok)
    expected = np.array([c[2] for c in CASES], dtype=np.int8)
    np.testing.assert_array_equal(out.failure, expected)
    np.testing.assert_array_equal(out.success, expected == Failure.NONE)
    assert out.failure.dtype == np.int8
    # landed / landing only for real table-plane contacts of real hits
    landed = np.array([c[0][0] == LANDED and c[1] for c in CASES])
    np.testing.assert_array_equal(out.landed, landed)
    ends = np.array([c[0][1][:2] for c in CASES])
    np.testing.assert_array_equal(out.landing, np.where(landed[:, None], ends, 0.0))
    crossed = np.array([c[0][2] and c[1] for c in CASES])
    np.testing.assert_array_equal(out.net_crossed, crossed)
    heights = np.array([c[0][3] for c in CASES])
    np.testing.assert_array_equal(out.net_height, np.where(crossed, heights, 0.0))
    counts = out.counts()
    assert sum(counts.values()) == len(CASES)
    assert counts["none"] == 3 and counts["long"] == 3 and counts["no_hit"] == 2


def test_select_and_shape_check() -> None:
    fl = flights([c[0] for c in CASES[:4]])
    out = classify_return(fl, np.ones(4, dtype=bool))
    sub = out.select(np.array([0, 3]))
    assert isinstance(sub, ReturnOutcome) and len(sub) == 2
    np.testing.assert_array_equal(sub.failure, [Failure.NONE, Failure.LONG])
    with pytest.raises(ValueError, match="hit_ok"):
        classify_return(fl, np.ones(3, dtype=bool))


def test_real_returns(vectors: dict) -> None:
    """The episode vector's shooting stroke succeeds; variations of it fail as they must."""
    case = vectors["episode"][0]
    hit, plan = case["hit"], case["shooting_plan"]
    v1, w1 = racket_rebound(hit["v"], hit["w"], plan["V_R"], plan["n"], PARAMS)
    # Same stroke, and the same v1 scaled: slower → short/net, much faster → long.
    v = np.array([v1, 0.3 * v1, 2.5 * v1, [v1[0] + 4.0, v1[1], v1[2]]])
    w = np.repeat(w1[None], 4, axis=0)
    p = np.repeat(np.array(hit["p"])[None], 4, axis=0)
    fl = fly(p, v, w, PARAMS, dt=0.001, stop_on_table=True)
    out = classify_return(fl, np.ones(4, dtype=bool))
    assert out.failure[0] == Failure.NONE
    np.testing.assert_allclose(out.landing[0], case["target"]["p_d"][:2], atol=1e-5)
    assert out.net_height[0] == pytest.approx(case["target"]["z_n"], abs=1e-5)
    assert out.failure[1] in (Failure.SHORT, Failure.NET)
    assert out.failure[2] == Failure.LONG
    assert out.failure[3] == Failure.WIDE
    # A success really is over the net and inside the opponent's half.
    assert out.net_height[0] >= 0.1525 + R and -1.37 <= out.landing[0, 1] < 0
