"""A tiny real-world study: results.json schema, the learning curve's consistency, the report's
numbers, figures, separate test strokes, and bad settings."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from spinback.experiments.figures import figure_deviations
from spinback.experiments.metrics import EpisodeErrors
from spinback.experiments.realworld import (
    CALIBRATED,
    POLICIES,
    RealWorldStudyConfig,
    best_fine_tuned_round,
    calibrate_world,
    realworld_report,
    run_realworld,
    world_test_rng,
    world_validation_rng,
)
from spinback.experiments.realworld_report import world_lines
from spinback.learning.policy import DrlPolicy
from spinback.physics import BallParams, Failure
from spinback.reality import RealWorld, read_strokes
from spinback.reality.world_file import default_world
from tests.cli.test_evaluate import KEYS
from tests.tiny import TINY_TRAIN

TINY = RealWorldStudyConfig(
    strokes=30,
    stroke_batch=15,
    test_strokes=40,
    validation_strokes=30,
    episodes=200,
    calibration_serves=12,
    racket_strokes=15,
    racket_fit={"min_strokes": 5},
    train_overrides=TINY_TRAIN,
    finetune={"updates": 60, "batch_size": 32},
)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("realworld") / "study"
    events = []
    payload = run_realworld(out, TINY, progress=lambda *e: events.append(e))
    return out, payload, events


def test_results_json_schema(study) -> None:
    out, payload, events = study
    data = json.loads((out / "results.json").read_text())
    assert data == payload
    run = data["run"]
    assert {
        "command",
        "seed",
        "strokes",
        "test_strokes",
        "wall_time_s",
        "versions",
        "target",
    } <= set(run)
    assert run["camera"]["rate_hz"] == 200.0 and run["train_config"]["group"] == "100-2-2-2"
    assert [r["policy"] for r in data["results"]] == list(POLICIES)
    for r in data["results"]:
        assert set(r) == KEYS | {"eta_ci", "within_0_2_m"}
        assert r["episodes"] == 40 and r["group"] == "realworld"
        assert r["eta_ci"][0] <= r["eta"] <= r["eta_ci"][1] and r["within_0_2_m"] <= r["eta"]
        assert sum(r["failures"].values()) == round(40 * (1 - r["eta"]))
    by = {r["policy"]: r for r in data["results"]}
    assert by["oracle"]["spin_error_std_rad_s"] == [0.0, 0.0, 0.0]  # it reads the truth
    assert {e[0] for e in events} == {"calibrate", "pretrain", "evaluate", "finetune"}


def test_learning_curve_is_consistent_with_the_table(study) -> None:
    out, payload, _ = study
    curve = payload["learning_curve"]
    assert [c["strokes"] for c in curve] == [0, 15, 30]
    by = {r["policy"]: r for r in payload["results"]}
    # Round 0 is the pre-trained policy on the same test strokes: the very same η.
    assert curve[0]["eta"] == by["drl-sim"]["eta"]
    # The final policy is the round of best validation η, and its test η is that round's.
    chosen = [c for c in curve if c["chosen"]]
    assert len(chosen) == 1 and chosen[0]["validation_eta"] == max(
        c["validation_eta"] for c in curve
    )
    assert chosen[0]["eta"] == by["drl-finetuned"]["eta"]
    assert payload["run"]["chosen_round"]["strokes"] == chosen[0]["strokes"]
    target = payload["run"]["target"]
    assert target["final_eta"] == by["drl-finetuned"]["eta"]
    versus = payload["run"]["comparisons"]["drl-finetuned vs drl-sim"]
    assert target["above_pretrained"] == versus["a_better"]
    assert target["met"] == (
        target["final_eta"] >= 0.95 and versus["a_better"] and target["above_fit"]
    )
    log = read_strokes(out / "finetune" / "strokes.csv")
    assert len(log) == 30 and log.has_spin.all()


def test_diagnostics_reproduce_the_table(study) -> None:
    """Fed its own estimate, the diagnosis strokes exactly the test strokes of the table."""
    _, payload, _ = study
    by = {r["policy"]: r for r in payload["results"]}
    for name in ("drl-sim", "drl-finetuned"):
        d = payload["diagnostics"][name]
        assert d["eta_as_deployed"] == by[name]["eta"]
        assert 0.0 <= d["eta_true_state"] <= 1.0 and d["position_error_mean_m"] > 0.0
    # The encoder is frozen: the same hitting-plane errors before and after fine-tuning.
    sim, tuned = payload["diagnostics"]["drl-sim"], payload["diagnostics"]["drl-finetuned"]
    assert sim["position_error_mean_m"] == tuned["position_error_mean_m"]
    if payload["run"]["chosen_round"]["stage"] == "pretrained":
        assert sim["eta_true_spin"] == tuned["eta_true_spin"]


def _first_frames_shared(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether any ball's first camera frame in ``a`` is also one in ``b``."""
    both = np.isfinite(a).all(axis=1)[:, None] & np.isfinite(b).all(axis=1)[None, :]
    return bool((np.all(np.isclose(a[:, None], b[None, :], atol=1e-9), axis=2) & both).any())


def test_the_three_stroke_sets_are_disjoint(study) -> None:
    out, payload, _ = study
    world = RealWorld(default_world())
    log = read_strokes(out / "finetune" / "strokes.csv")
    test = world.serve(40, world_test_rng(TINY.seed)).tasks.positions[:, 0]
    validation = world.serve(30, world_validation_rng(TINY.seed)).tasks.positions[:, 0]
    tuning = log.positions[:, 0]
    assert not _first_frames_shared(test, tuning)
    assert not _first_frames_shared(test, validation)
    assert not _first_frames_shared(validation, tuning)
    # The test strokes of the study are those of world_test_rng: drl-sim's errors replay.
    replay = RealWorld(default_world()).play(
        DrlPolicy.load(out / "pretrain", params=BallParams.from_dict(payload["run"]["params"])),
        40,
        world_test_rng(TINY.seed),
    )[1]
    saved = EpisodeErrors.load(out / "errors_drl-sim.npz")
    assert np.array_equal(replay.episode.outcome.success, saved.success)


def test_nothing_is_chosen_on_the_test_strokes(tmp_path, monkeypatch) -> None:
    """The final round is fixed before the first test stroke is served, and from the
    validation η alone."""
    from spinback.experiments import realworld

    served_tests: list[int] = []
    real_test_rng = realworld.world_test_rng

    def counting_test_rng(seed: int):
        served_tests.append(seed)
        return real_test_rng(seed)

    chosen_on: list[list] = []
    real_choose = realworld.best_fine_tuned_round

    def guarded_choose(curve):
        assert not served_tests, "a test stroke was played before the final round was chosen"
        chosen_on.append([{k: c[k] for k in c if k != "run_dir"} for c in curve])
        return real_choose(curve)

    monkeypatch.setattr(realworld, "world_test_rng", counting_test_rng)
    monkeypatch.setattr(realworld, "best_fine_tuned_round", guarded_choose)
    config = dataclasses.replace(TINY, strokes=20, stroke_batch=10, test_strokes=20)
    payload = run_realworld(tmp_path / "s", config)
    assert len(chosen_on) == 1 and served_tests
    # What the choice saw holds no test result.
    for c in chosen_on[0]:
        assert "test" not in " ".join(c) and c["eta"] == c["validation_eta"]
    assert payload["run"]["chosen_round"]["validation_eta"] == max(
        c["validation_eta"] for c in payload["learning_curve"]
    )


def test_the_choice_reads_validation_only() -> None:
    curve = [
        {"strokes": 0, "validation_eta": 0.5, "eta": 0.9},
        {"strokes": 50, "validation_eta": 0.7, "eta": 0.1},
        {"strokes": 100, "validation_eta": 0.7, "eta": 0.99},
        {"strokes": 350, "validation_eta": 0.9, "eta": 0.99},  # beyond the stroke budget
    ]
    assert best_fine_tuned_round(curve)["strokes"] == 50  # the earlier of a tie
    with pytest.raises(ValueError, match="validation"):
        best_fine_tuned_round([{"strokes": 0, "eta": 0.9}])


def test_report_text_follows_the_world(study) -> None:
    _, payload, _ = study
    run = payload["run"]
    here = world_lines(run["world"], run["params"])
    other = dict(run["world"])
    other["ball"] = {**run["world"]["ball"], "aero": "constant", "e_n_slope": 0.0}
    other["camera"] = {**run["world"]["camera"], "rotation_deg": [0, 0, 0], "offset_mm": [0, 0, 0]}
    other["serving"] = {**run["world"]["serving"], "deepmind_share": 0.0}
    there = world_lines(other, run["params"])
    assert here != there
    assert "spin-ratio lift" in " ".join(here) and "spin-ratio lift" not in " ".join(there)
    assert "extrinsics off" in " ".join(here) and "exact extrinsics" in " ".join(there)
    assert "DeepMind" in " ".join(here) and "DeepMind" not in " ".join(there)
    report = realworld_report(
        payload["results"],
        curve=payload["learning_curve"],
        diagnostics={},
        mean_abs_x={},
        figures=[],
        run={**run, "world": other},
    )
    assert "exact extrinsics" in report and "spin-ratio lift" not in report


def test_report_holds_the_numbers_and_figures_exist(study) -> None:
    out, payload, _ = study
    report = (out / "report.md").read_text()
    for r in payload["results"]:
        assert f"| {r['policy']} | {100 * r['eta']:.1f} % [" in report
    for paper in ("71.9 % of 292 test strokes", "16.0 % of 100 test strokes", "| 209 |", "| 72 |"):
        assert paper in report
    assert ("**Met.**" in report) == payload["run"]["target"]["met"]
    assert "## What limits the DRL policy" in report and "model_error_world.json" in report
    helps = payload["run"]["comparisons"]["drl-finetuned vs drl-sim"]["a_better"]
    assert ("Fine-tuning helps" in report) == helps
    for c in payload["learning_curve"]:
        assert (
            f"| {c['strokes']} | {c['stage']} | {100 * c['validation_eta']:.1f} % | "
            f"{100 * c['eta']:.1f} % |" in report
        )
    figures = sorted((out / "figures").glob("*.png"))
    assert {f.name for f in figures} == {
        "deviations.png",
        "learning_curve.png",
        "errors_overlaid.png",
    }
    for f in figures:
        assert f.stat().st_size > 5000 and f"figures/{f.name}" in report


def test_rerun_with_other_settings_is_refused(study) -> None:
    out, _, _ = study
    with pytest.raises(ValueError, match="other settings"):
        run_realworld(out, dataclasses.replace(TINY, strokes=31))


def test_checkpoint_with_another_camera_is_refused(tmp_path) -> None:
    from spinback.learning.config import TrainConfig
    from spinback.learning.train import train

    run = tmp_path / "run8ms"  # trained with the environment's 8 ms frames
    train(TrainConfig.from_dict({**TINY_TRAIN, "episodes": 100}), run)
    with pytest.raises(ValueError, match=r"0\.008 s apart; the lab's camera gives 20 frames"):
        run_realworld(tmp_path / "study", TINY, checkpoint=run)


def test_bad_settings() -> None:
    with pytest.raises(ValueError, match=r"RealWorldStudyConfig\.strokes"):
        RealWorldStudyConfig(strokes=0)
    with pytest.raises(ValueError, match="may not set group"):
        RealWorldStudyConfig(train_overrides={"group": "100-0-0-0"})
    with pytest.raises(ValueError, match="unknown TrainConfig field"):
        RealWorldStudyConfig(train_overrides={"epizodes": 3})
    with pytest.raises(ValueError, match="unknown FinetuneConfig field"):
        RealWorldStudyConfig(finetune={"updatez": 3})
    with pytest.raises(ValueError, match="group"):
        RealWorldStudyConfig(group="fast")
    with pytest.raises(ValueError, match="racket_strokes"):
        RealWorldStudyConfig(racket_strokes=-1)
    with pytest.raises(ValueError, match="landing_sigma"):
        RealWorldStudyConfig(racket_fit={"landing_sigma": -1.0})
    with pytest.raises(ValueError, match="unknown LabCamera field"):
        RealWorldStudyConfig(lab={"fps": 200})
    with pytest.raises(ValueError, match="n_points"):
        RealWorldStudyConfig(lab={"n_points": 1})


def test_deviation_figure_with_a_policy_that_never_lands_in(tmp_path) -> None:
    n = 20
    rng = np.random.default_rng(0)
    good = EpisodeErrors(
        success=np.ones(n, dtype=bool),
        failure=np.zeros(n, dtype=np.int8),
        landing_error=rng.normal(0, 0.1, (n, 2)),
        net_height_error=rng.normal(0, 0.05, n),
        reward=np.zeros(n),
        spin_error=None,
    )
    bad = EpisodeErrors(
        success=np.zeros(n, dtype=bool),
        failure=np.full(n, int(Failure.NET), dtype=np.int8),
        landing_error=np.zeros((n, 2)),
        net_height_error=np.zeros(n),
        reward=-np.ones(n),
        spin_error=None,
    )
    path = tmp_path / "dev.png"
    figure_deviations({"fit": good, "traditional": bad}, path)
    assert path.stat().st_size > 5000


def test_calibration_from_the_camera_recovers_the_world_physics() -> None:
    """Stage 0 sees only camera frames of 30 serves, yet finds the world's coefficients (which
    differ from Table 1 by 6-30 %) to about 1 %, within a few of its stated σ."""
    world = RealWorld()
    truth = world.config.ball
    cal = calibrate_world(world, 30, seed=0)
    assert cal.success and cal.n_trajectories == 30
    tolerance = {"C_d": 0.01, "C_m": 0.03, "e_n": 0.005, "mu": 0.01, "spin_decay": 0.1}
    for name, rel in tolerance.items():
        value, sigma = cal.estimates[name]
        assert value == pytest.approx(getattr(truth, name), rel=rel), name
        assert abs(value - getattr(truth, name)) < 5 * sigma, name
    assert set(CALIBRATED) <= set(cal.estimates)
    # The residuals are the camera's noise (uniform ±2 mm: σ = 1.15 mm), not model error.
    assert np.all(np.abs(cal.residual_rms - 2e-3 / np.sqrt(3)) < 1.5e-4)
    # The racket is not seen by a serve: it keeps the base values.
    table1 = BallParams()
    assert (cal.params.k_v, cal.params.e_r, cal.params.k_w) == (table1.k_v, table1.e_r, table1.k_w)


def test_the_study_plans_with_its_calibration(study) -> None:
    out, payload, events = study
    run = payload["run"]
    assert run["physics"] == "calibrated"
    saved = json.loads((out / "calibration.json").read_text())
    assert BallParams.from_dict(saved["params"]) == BallParams.from_dict(run["params"])
    coefficients = run["calibration"]["coefficients"]
    assert set(coefficients) >= {"C_d", "C_m", "spin_decay", "e_n", "mu"}
    # The world's lift saturates with the spin ratio: the constant-C_m fit of the serves
    # cannot give back its slope at S → 0 (model error that calibration does not close).
    assert abs(coefficients["C_m"]["fitted"] / coefficients["C_m"]["world"] - 1) > 0.2
    # The pre-trained run simulated the calibrated physics, not Table 1 nor the world's.
    pre = BallParams.load(out / "pretrain" / "params.json")
    assert pre == BallParams.from_dict(run["params"]) != BallParams()
    assert ("calibrate", 1, 1) in events
    assert "Calibration: 12 serves" in (out / "report.md").read_text()


def test_given_params_skip_the_calibration(study, tmp_path) -> None:
    out = tmp_path / "given"
    config = dataclasses.replace(TINY, strokes=10, stroke_batch=10, test_strokes=10)
    pretrained = study[0] / "pretrain"
    payload = run_realworld(out, config, checkpoint=pretrained, params=BallParams())
    assert payload["run"]["physics"] == "given" and payload["run"]["calibration"] is None
    assert not (out / "calibration.json").exists()
