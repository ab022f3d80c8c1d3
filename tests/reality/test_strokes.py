"""The stroke log: write → read round trip, malformed files, reward from the log."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from spinback.control.policies import OraclePolicy
from spinback.env.reward import RewardConfig, reward
from spinback.physics import Failure
from spinback.reality import (
    REALITY_BALL,
    CameraConfig,
    RealityConfig,
    RealWorld,
    StrokeLog,
    read_strokes,
    reward_from_log,
    stroke_columns,
    write_strokes,
)
from spinback.reality.strokes import OUTCOME_NAMES


@pytest.fixture(scope="module")
def played():
    """60 strokes of the default world by an oracle, with dropped frames and failures."""
    world = RealWorld()
    return world.play(OraclePolicy(), 60, np.random.default_rng(0), reveal_truth=True)


def _equal(a: StrokeLog, b: StrokeLog) -> None:
    for name in StrokeLog.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype or name == "serve", name
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_round_trip(tmp_path: Path, played) -> None:
    log, result = played
    assert len(log) == 60 and log.n_points == 20
    assert np.isnan(log.positions).any(), "the default camera drops frames"
    assert (~log.success).any(), "Table-1 oracle in reality: some failures to log"
    path = tmp_path / "session" / "strokes.csv"
    write_strokes(path, log)
    back = read_strokes(path)
    _equal(log, back)
    assert [p.name for p in path.parent.iterdir()] == ["strokes.csv"]  # no temporary left
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header) == stroke_columns(20)
    # The log holds what the policy commanded, not what the robot executed.
    np.testing.assert_array_equal(
        log.racket_velocity[log.feasible], result.command.velocity[log.feasible]
    )
    req = back.request()
    assert req.truth is None and req.obs_dt == pytest.approx(0.005)
    np.testing.assert_array_equal(req.positions, result.balls.tasks.positions)


def test_empty_log_and_optional_columns(tmp_path: Path, played) -> None:
    log, _ = played
    empty = log.select(np.zeros(len(log), dtype=bool))
    write_strokes(tmp_path / "e.csv", empty)
    assert len(read_strokes(tmp_path / "e.csv")) == 0
    # A log without the optional columns (serve, spin_*) is read with their defaults.
    write_strokes(tmp_path / "a.csv", log)
    rows = list(csv.reader((tmp_path / "a.csv").read_text().splitlines()))
    drop = {rows[0].index(c) for c in ("serve", "spin_x", "spin_y", "spin_z")}
    with (tmp_path / "b.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows([[x for j, x in enumerate(r) if j not in drop] for r in rows])
    b = read_strokes(tmp_path / "b.csv")
    assert not b.has_spin.any() and np.all(b.serve == "")
    np.testing.assert_array_equal(b.landing, log.landing)


def test_reward_from_log_is_the_env_reward(tmp_path: Path) -> None:
    """With exact outcome measurement, the log's reward is the episode's reward exactly."""
    cfg = RealityConfig(camera=CameraConfig(outcome_noise_mm=(0.0, 0.0, 0.0)))
    log, result = RealWorld(cfg).play(
        OraclePolicy(), 40, np.random.default_rng(1), reveal_truth=True
    )
    write_strokes(tmp_path / "s.csv", log)
    back = read_strokes(tmp_path / "s.csv")
    np.testing.assert_array_equal(reward_from_log(back), result.episode.reward)
    custom = RewardConfig(a0=20.0, a1=3.0, b1=-0.1, a2=5.0, b2=-1.1)
    ep = result.episode
    expect = reward(ep.landing_error, ep.net_height_error, ep.outcome.success, custom)
    np.testing.assert_allclose(reward_from_log(back, custom), expect, atol=1e-15)
    assert np.all(reward_from_log(back)[~back.success] == -1.0)


def test_reward_from_log_with_measurement_noise(played) -> None:
    """With the camera's ±2 mm, the logged reward is Eq. (24) of the measured errors."""
    log, result = played
    ok = log.success
    dP = np.where(ok[:, None], result.measured_landing - log.target, 0.0)
    dH = np.where(ok, result.measured_net_height - log.net_height, 0.0)
    np.testing.assert_allclose(reward_from_log(log), reward(dP, dH, ok), atol=1e-15)
    assert np.max(np.abs(reward_from_log(log) - result.episode.reward)) < 0.05


def _rewrite(src: Path, dst: Path, edit) -> Path:
    rows = list(csv.reader(src.read_text().splitlines()))
    edit(rows)
    with dst.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return dst


def _set(rows, r: int, column: str, value: str) -> None:
    rows[r + 1][rows[0].index(column)] = value


def _add(rows, column: str) -> None:
    rows[0].append(column)
    for r in rows[1:]:
        r.append("1")


def _drop(rows, column: str) -> None:
    j = rows[0].index(column)
    for r in rows:
        r.pop(j)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda rows: _drop(rows, "target_y"), "missing column.*target_y"),
        (lambda rows: _drop(rows, "z_07"), "missing column.*z_07"),
        (lambda rows: _set(rows, 3, "target_x", "nan"), r"row 3 \(line 5\).*target_x"),
        (lambda rows: _set(rows, 2, "net_height_set", ""), r"row 2 \(line 4\).*net_height_set"),
        (lambda rows: _set(rows, 4, "outcome", "in"), r"row 4 \(line 6\).*unknown outcome 'in'"),
        (lambda rows: _set(rows, 1, "y_03", ""), r"row 1 \(line 3\).*x_03, y_03, z_03"),
        (
            lambda rows: _set(rows, 5, "t_04", "0.001"),
            r"row 5 \(line 7\).*timestamps must increase",
        ),
        (lambda rows: _set(rows, 6, "vr_y", "fast"), r"row 6 \(line 8\).*vr_y: 'fast' is not"),
        (
            lambda rows: _set(rows, 0, "feasible", "yes"),
            r"row 0 \(line 2\).*feasible must be 0 or 1",
        ),
        (lambda rows: _set(rows, 7, "stroke", "3"), r"row 7 \(line 9\).*stroke id 3 is repeated"),
        (lambda rows: _set(rows, 2, "n_z", "5"), r"row 2 \(line 4\).*unit normal"),
        (
            lambda rows: _add(rows, "bogus"),
            "unknown column.*bogus",
        ),
    ],
)
def test_malformed_files(tmp_path: Path, played, edit, match) -> None:
    log, _ = played
    good = tmp_path / "good.csv"
    write_strokes(good, log)
    bad = _rewrite(good, tmp_path / "bad.csv", edit)
    with pytest.raises(ValueError, match=match) as info:
        read_strokes(bad)
    assert str(bad) in str(info.value)


def test_outcome_consistency_errors(tmp_path: Path, played) -> None:
    log, _ = played
    good = tmp_path / "good.csv"
    write_strokes(good, log)
    i = int(np.flatnonzero(log.success)[0])
    bad = _rewrite(good, tmp_path / "b1.csv", lambda rows: _set(rows, i, "land_x", ""))
    with pytest.raises(ValueError, match=f"row {i} .*land_x, land_y must be all given"):
        read_strokes(bad)

    def no_landing(rows):
        _set(rows, i, "land_x", "")
        _set(rows, i, "land_y", "")

    bad = _rewrite(good, tmp_path / "b2.csv", no_landing)
    with pytest.raises(ValueError, match=f"row {i} .*a success needs its landing point"):
        read_strokes(bad)
    bad = _rewrite(good, tmp_path / "b3.csv", lambda rows: _set(rows, i, "feasible", "0"))
    with pytest.raises(ValueError, match=f"row {i} .*refused stroke must be no_hit"):
        read_strokes(bad)
    bad = _rewrite(good, tmp_path / "b4.csv", lambda rows: _set(rows, i, "outcome", "no_hit"))
    with pytest.raises(ValueError, match=f"row {i} .*no_hit stroke has no return"):
        read_strokes(bad)
    bad = _rewrite(good, tmp_path / "b5.csv", lambda rows: rows[3].pop())
    with pytest.raises(ValueError, match=r"row 2 .*fields, the header has"):
        read_strokes(bad)
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ValueError, match="empty file"):
        read_strokes(tmp_path / "empty.csv")
    with pytest.raises(ValueError, match="cannot read"):
        read_strokes(tmp_path / "missing.csv")


def test_outcome_names_and_direct_construction(played) -> None:
    assert OUTCOME_NAMES[Failure.NONE] == "success"
    assert OUTCOME_NAMES[Failure.NO_HIT] == "no_hit"
    log, _ = played
    fields = {name: getattr(log, name) for name in StrokeLog.__dataclass_fields__}
    bad_outcome = fields["outcome"].copy()
    bad_outcome[0] = 9
    with pytest.raises(ValueError, match="stroke log row 0: unknown outcome code 9"):
        StrokeLog(**{**fields, "outcome": bad_outcome})
    with pytest.raises(ValueError, match="shape"):
        StrokeLog(**{**fields, "target": fields["target"][:, :1]})
    joined = StrokeLog.concatenate([log.select(np.arange(10)), log.select(np.arange(10, 20))])
    np.testing.assert_array_equal(joined.stroke, log.stroke[:20])
    with pytest.raises(ValueError, match="repeated"):
        StrokeLog.concatenate([log.select(np.arange(3)), log.select(np.arange(3))])
    assert REALITY_BALL.k_m == pytest.approx(0.0078)
