"""``spinback calibrate-racket``: a stroke log in, the params with a fitted racket out, readable by
--params; bad logs and a too-short log are refused with the reason."""

from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from spinback.cli.main import app
from spinback.control.estimate import FitConfig
from spinback.control.policies import FitPolicy
from spinback.physics import BallParams
from spinback.reality import RealWorld, write_strokes
from spinback.reality.world_file import default_world


def _log(tmp_path, n: int):
    world = RealWorld(default_world())
    table1 = BallParams()
    params = world.config.ball.replace(e_r=table1.e_r, k_v=table1.k_v, k_w=table1.k_w)
    fit = FitConfig.for_window(100.0, (2.0, 2.0, 2.0), streaming=False)
    log, _ = world.play(FitPolicy(params, fit), n, np.random.default_rng(2))
    path = tmp_path / "strokes.csv"
    write_strokes(path, log)
    params_path = tmp_path / "lab.json"
    params.save(params_path)
    return path, params_path, params


def test_writes_params_with_the_fitted_racket(tmp_path) -> None:
    strokes, lab, params = _log(tmp_path, 80)
    out = tmp_path / "racket.json"
    args = ["calibrate-racket", "--strokes", str(strokes), "--params", str(lab), "--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "racket calibration from" in res.output and "median landing error" in res.output
    fitted = BallParams.load(out)
    data = json.loads(out.read_text())
    assert fitted.e_r == data["coefficients"]["e_r"]["fitted"] != params.e_r
    # Only the racket moved.
    assert fitted.replace(e_r=params.e_r, k_v=params.k_v, k_w=params.k_w) == params
    assert abs(data["landing_bias_after_m"][1]) < abs(data["landing_bias_before_m"][1])


def test_refuses_a_short_log_and_a_missing_file(tmp_path) -> None:
    strokes, lab, _ = _log(tmp_path, 8)
    out = tmp_path / "racket.json"
    args = ["calibrate-racket", "--strokes", str(strokes), "--params", str(lab), "--out", str(out)]
    res = CliRunner().invoke(app, args)
    assert res.exit_code != 0 and "at least 20" in res.output and not out.exists()
    res = CliRunner().invoke(
        app,
        ["calibrate-racket", "--strokes", str(tmp_path / "nope.csv"), "--out", str(out)],
        env={"COLUMNS": "300"},  # the path on one line of the error box
    )
    assert res.exit_code != 0 and "nope.csv" in res.output


def test_a_calibration_without_sigma_or_bias_is_printed_and_written(tmp_path, monkeypatch) -> None:
    """A singular fit has no σ and a log whose predicted returns never land has no bias: the
    table says n/a and the JSON holds null, where the command used to crash on the format."""
    import dataclasses

    import spinback.reality as reality

    real = reality.calibrate_racket

    def without(*args, **kwargs):  # type: ignore[no-untyped-def]
        cal = real(*args, **kwargs)
        nan = float("nan")
        return dataclasses.replace(
            cal, sigma=dict.fromkeys(cal.sigma, nan), landing_bias_after=(nan, nan)
        )

    monkeypatch.setattr(reality, "calibrate_racket", without)
    strokes, lab, _ = _log(tmp_path, 40)
    out = tmp_path / "racket.json"
    args = ["calibrate-racket", "--strokes", str(strokes), "--params", str(lab), "--out", str(out)]
    res = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert res.exit_code == 0, res.output
    assert "± n/a" in res.output and "→ (n/a, n/a) mm" in res.output
    data = json.loads(out.read_text())
    assert data["coefficients"]["e_r"]["sigma"] is None
    assert data["landing_bias_after_m"] == [None, None]
