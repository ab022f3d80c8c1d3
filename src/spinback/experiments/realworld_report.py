"""The real-world study's report: markdown from the study's results, beside the paper's numbers.

:func:`realworld_report` writes the table of every policy beside the paper's §V-B figures, the
fine-tuning target (:func:`fine_tuning_target`), the learning curve, what limits the DRL
policy, how the baselines differ from the paper's, the calibration and how the run was made.
It takes plain values (the results objects, the learning curve, the diagnostics and the run's
record, as :func:`spinback.experiments.realworld.run_realworld` gathers them), never the
study's objects, so it imports neither the world nor the learning code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from spinback.experiments.metrics import FAILURE_NAMES

__all__ = [
    "PAPER_REAL",
    "POLICIES",
    "TARGET_ETA",
    "TARGET_STROKES",
    "best_fine_tuned_round",
    "fine_tuning_target",
    "realworld_report",
    "world_lines",
]

#: Policies of the study, in report order.
POLICIES = (
    "traditional",
    "drl-sim",
    "drl-finetuned",
    "drl-parabolic",
    "fit",
    "fit-racket",
    "oracle",
)
#: The paper's real-robot figures (§V-B): η over its test strokes and the mean x landing
#: deviation, m (72 mm and 209 mm: §VI).
PAPER_REAL = {
    "drl": {"eta": 0.719, "strokes": 292, "landing_x_mean_m": 0.072},
    "traditional": {"eta": 0.16, "strokes": 100, "landing_x_mean_m": 0.209},
}
#: The fine-tuning target: the final policy's test η reaches this ...
TARGET_ETA = 0.95
#: ... within this many fine-tuning strokes, significantly above the pre-trained policy and
#: above ``fit``.
TARGET_STROKES = 300


#: How the study's physics were obtained, as the report says it.
_PHYSICS = {
    "calibrated": "calibrated",
    "given": "the given (--params)",
    "table1": "Table-1",
}


def _calibration_lines(calibration: Mapping[str, Any] | None) -> list[str]:
    """The report's calibration section (empty without a calibration)."""
    if not calibration:
        return []
    rms = ", ".join(f"{1e3 * x:.2f}" for x in calibration["residual_rms_m"])
    lines = [
        "",
        f"## Calibration: {calibration['serves']} serves watched by the camera",
        "",
        "Before the first stroke, the camera recorded serves to the hitting plane (no stroke) "
        "and `spinback.calibrate.calibrate` fitted the coefficients below, one spin per serve "
        "as a nuisance parameter; the simulation and every policy but the oracle plan with "
        "them. The world's own values are known only because the world is a stand-in (in a "
        "world of another model form they are that model's parameters, not the same "
        "quantities). The racket rebound keeps Table 1 (a serve never touches the racket).",
        "",
        "| coefficient | fitted ± 1σ | world (truth) | Table 1 |",
        "|---|---|---|---|",
    ]
    for name, c in calibration["coefficients"].items():
        sigma = "n/a" if c["sigma"] is None else f"{c['sigma']:.2g}"
        lines.append(
            f"| {name} | {c['fitted']:.4g} ± {sigma} | {c['world']:.4g} | {c['table1']:.4g} |"
        )
    lines += [
        "",
        f"{calibration['recordings_used']} recordings, {calibration['samples']} frames "
        f"({calibration['outliers']} dropped as outliers), residual RMS x, y, z = {rms} mm.",
    ]
    return lines


def _racket_lines(racket: Mapping[str, Any] | None, world: Mapping[str, Any]) -> list[str]:
    """The report's racket-calibration section (empty without one)."""
    if not racket:
        return []
    ball = world.get("ball") or {}
    slope = (world.get("racket") or {}).get("e_r_slope")
    bias0, bias1 = racket["landing_bias_before_m"], racket["landing_bias_after_m"]
    rms0, rms1 = racket["landing_rms_before_m"], racket["landing_rms_after_m"]
    lines = [
        "",
        f"## Racket calibration: {racket['strokes']} logged strokes",
        "",
        "`spinback.reality.calibrate_racket` fitted the racket coefficients of the planner's "
        "model (Eqs. (7)-(11)) to the logged strokes' measured landings and net heights, "
        "each stroke's hitting-plane state estimated by the trajectory fit from its frames, "
        "with a prior at the study's values.",
        "",
        "| coefficient | fitted ± 1σ | prior (the study's) | world (truth) |",
        "|---|---|---|---|",
    ]
    for name, c in racket["coefficients"].items():
        truth = ball.get(name)
        truth_text = "—" if truth is None else f"{truth:.4g}"
        if name == "e_r" and slope:
            truth_text += f" − {slope:g}·\\|u_n\\|"  # escaped: a table cell
        lines.append(
            f"| {name} | {c['fitted']:.4g} ± {c['sigma']:.2g} | {c['prior']:.4g} | {truth_text} |"
        )
    lines += [
        "",
        f"Median measured − predicted landing (x, y): {_vec([1e3 * x for x in bias0], 0)} mm "
        f"under the prior, {_vec([1e3 * x for x in bias1], 0)} mm under the fit; RMS "
        f"{_vec([1e3 * x for x in rms0], 0)} → {_vec([1e3 * x for x in rms1], 0)} mm. Net "
        f"height: {1e3 * racket['net_bias_before_m']:.0f} → "
        f"{1e3 * racket['net_bias_after_m']:.0f} mm. The fitted values are effective ones: "
        "they absorb whatever systematic stroke error the three coefficients can mimic.",
    ]
    return lines


def best_fine_tuned_round(curve: Sequence[Mapping[str, Any]]) -> Mapping[str, Any]:
    """The round the final policy is taken from: the highest **validation** η among the rounds
    within :data:`TARGET_STROKES` strokes, round 0 (the pre-trained policy) included, the
    earlier round on a tie. Only ``validation_eta`` is read: test results cannot choose.

    Raises:
        ValueError: no round within the budget has a validation η.
    """
    within = [
        c for c in curve if c["strokes"] <= TARGET_STROKES and c.get("validation_eta") is not None
    ]
    if not within:
        raise ValueError("no round within the stroke budget has a validation η to choose on")
    return max(within, key=lambda c: (c["validation_eta"], -c["strokes"]))


def fine_tuning_target(
    results: Sequence[Mapping[str, Any]],
    comparisons: Mapping[str, Mapping[str, Any]],
    strokes: int,
) -> dict[str, Any]:
    """JSON-ready: the target and whether the final policy meets it on the test strokes.

    Met when the final policy (``drl-finetuned``, chosen on validation after ``strokes``
    fine-tuning strokes ≤ :data:`TARGET_STROKES`) has a test η ≥ :data:`TARGET_ETA`, is
    significantly above ``drl-sim`` in the paired comparison and above ``fit``.
    """
    by = {r["policy"]: r for r in results}
    final = by.get("drl-finetuned")
    versus = comparisons.get("drl-finetuned vs drl-sim")
    eta = None if final is None else final["eta"]
    checks = {
        "eta_reached": eta is not None and eta >= TARGET_ETA,
        "within_strokes": strokes <= TARGET_STROKES,
        "above_pretrained": bool(versus and versus["a_better"]),
        "above_fit": eta is not None and "fit" in by and eta > by["fit"]["eta"],
    }
    return {
        "eta": TARGET_ETA,
        "strokes": TARGET_STROKES,
        "final_eta": eta,
        "final_strokes": strokes,
        **checks,
        "met": all(checks.values()),
    }


def _mm(x: float | None, digits: int = 0) -> str:
    return "—" if x is None else f"{1e3 * x:.{digits}f}"


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _ci(r: Mapping[str, Any]) -> str:
    ci = r.get("eta_ci")
    return "" if not ci else f" [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def _vec(v: Sequence[float], digits: int = 1) -> str:
    return "(" + ", ".join(f"{x:.{digits}f}" for x in v) + ")"


def world_lines(world: Mapping[str, Any], planner: Mapping[str, Any]) -> list[str]:
    """Sentences describing the stand-in world, each computed from its config (``world``, as
    :func:`spinback.reality.world_file.world_to_dict` writes it), set against the model the
    policies plan with (``planner``, BallParams fields)."""
    ball, cam = world["ball"], world["camera"]
    robot, racket, serving = world["robot"], world.get("racket") or {}, world["serving"]
    aero = ball.get("aero", "constant")
    lines = []
    if aero == "spin_ratio":
        lines.append(
            f"- Flight: spin-ratio lift C_L = C_m S/(1 + S/S_0) with C_m {ball['C_m']:.3g}, "
            f"S_0 {ball.get('S_0', 0.25):g}; drag C_D = {ball['C_d']:g} + "
            f"{ball.get('C_d_re', 0.0):g}(Re/Re_ref − 1) + {ball.get('C_d_spin', 0.0):g} S "
            f"(Re_ref {ball.get('Re_ref', 2e4):g}); spin decay {ball['spin_decay']:g} 1/s."
        )
    else:
        lines.append(
            f"- Flight: constant C_D {ball['C_d']:g} and C_m {ball['C_m']:.3g}; spin decay "
            f"{ball['spin_decay']:g} 1/s."
        )
    slope = ball.get("e_n_slope", 0.0)
    lines.append(
        f"- Table: e_n = {ball['e_n']:g}"
        + (f" − {slope:g}·|v_z| s/m" if slope else " (constant)")
        + f", μ {ball['mu']:g}."
    )
    r_slope = racket.get("e_r_slope", 0.0)
    lines.append(
        f"- Racket: e_r = {ball['e_r']:g}"
        + (f" − {r_slope:g}·|u_n| s/m (floor {racket.get('e_r_floor', 0.3):g})" if r_slope else "")
        + f", k_v {ball['k_v']:g}, k_w {ball['k_w']:g} m⁻² (the planners' model: e_r "
        f"{planner.get('e_r', 0.73):g}, k_v {planner.get('k_v', 0.615):g}, k_w "
        f"{planner.get('k_w', 2570.0):g})."
    )
    extr = any(cam.get("rotation_deg", [0, 0, 0])) or any(cam.get("offset_mm", [0, 0, 0]))
    lines.append(
        f"- Camera: {cam['rate_hz']:g} Hz, {cam['n_points']} frames to the policy, noise "
        f"±{_vec(cam['noise_mm'])} mm, {100 * cam['drop_prob']:g} % dropped frames, latency "
        f"{1e3 * cam['latency']:g} ms; "
        + (
            f"extrinsics off by {_vec(cam['rotation_deg'], 2)}° and {_vec(cam['offset_mm'])} mm."
            if extr
            else "exact extrinsics."
        )
    )
    lines.append(
        f"- Robot: velocity gain {robot['velocity_gain']:g}, {100 * robot['velocity_error']:g} % "
        f"velocity noise, {robot['normal_error_deg']:g}° normal error, "
        f"{1e3 * robot['timing_error']:g} ms timing error."
    )
    share = serving.get("deepmind_share", 0.0)
    if serving["mode"] == "deepmind":
        source = "every serve replays a DeepMind recorded ball state"
    else:
        names = "/".join(p["name"] for p in serving["presets"])
        source = f"serving-robot presets ({serving['mode']}: {names})" + (
            f", {100 * share:g} % of serves replaying DeepMind recorded ball states"
            if share
            else ""
        )
    lines.append(f"- Serves: {source}.")
    return lines


def _comparison_sentence(c: Mapping[str, Any], a: str, b: str, what: str = "returned") -> str:
    lo, hi = c["difference_ci"]
    verdict = (
        f"**{a} is significantly better**"
        if c["a_better"]
        else (
            f"{b} is significantly better"
            if c["difference"] < 0 and c["p_value"] < 0.05
            else "no significant difference"
        )
    )
    return (
        f"{a} − {b} on the same {c['n']} test strokes: {100 * c['difference']:+.1f} points "
        f"(95 % CI {100 * lo:+.1f} to {100 * hi:+.1f}); {c['a_only']} strokes only {a} "
        f"{what}, {c['b_only']} only {b}; McNemar exact p = {c['p_value']:.3g}: {verdict}."
    )


def realworld_report(
    results: Sequence[Mapping[str, Any]],
    *,
    curve: Sequence[Mapping[str, Any]],
    diagnostics: Mapping[str, Mapping[str, float]],
    mean_abs_x: Mapping[str, float | None],
    figures: Sequence[str],
    run: Mapping[str, Any],
) -> str:
    """The study's report as markdown, every sentence computed from the run or quoted as the
    paper's with its section.

    Args:
        results: the results objects (docs/architecture.md), one per policy, with
            ``eta_ci`` and ``within_0_2_m``.
        curve: the learning curve (rounds with ``strokes``, ``validation_eta``, ``eta`` (test),
            ``within_0_2_m``, ``batch_success``, ``chosen``).
        diagnostics: policy → :func:`spinback.experiments.realworld.diagnose` of it.
        mean_abs_x: policy → mean |Δx| of the returns that landed in, m (None if none did).
        figures: figure paths relative to the report.
        run: how the run was made (``run`` of results.json: ``command``, ``seed``, ``strokes``,
            ``validation_strokes``, ``test_strokes``, ``world``, ``params``, ``comparisons``,
            ``target``, ``tuned_on``, ...).
    """
    by = {r["policy"]: r for r in results}
    paper = run.get("paper") or PAPER_REAL
    drl_p, trad_p = paper["drl"], paper["traditional"]
    paper_eta = {
        "traditional": f"{100 * trad_p['eta']:.1f} % of {trad_p['strokes']} test strokes",
        "drl-parabolic": f"{100 * drl_p['eta']:.1f} % of {drl_p['strokes']} test strokes",
    }
    paper_x = {
        "traditional": f"{1e3 * trad_p['landing_x_mean_m']:.0f}",
        "drl-parabolic": f"{1e3 * drl_p['landing_x_mean_m']:.0f}",
    }
    world_file = run.get("world_file")
    world_name = f"`{Path(world_file).name}`" if world_file else "given as an object"
    chosen = run.get("chosen_round") or {}
    lines = ["# spinback: the real-robot study (§V) in the stand-in real world", ""]
    lines += [
        f"World: {world_name}. The DRL policy is pre-trained in simulation (group "
        f"{run.get('group')}, {run.get('episodes')} episodes, "
        f"{_PHYSICS.get(str(run.get('physics')), 'Table-1')} physics, the lab's camera), then "
        f"fine-tuned online on up to {run.get('strokes')} strokes in the world (rounds of "
        f"{run.get('stroke_batch')}). Three disjoint sets of strokes, each from its own seeded "
        f"stream: the fine-tuning strokes, {run.get('validation_strokes')} validation strokes "
        f"(the final policy's round is chosen on these alone) and {run.get('test_strokes')} "
        "test strokes (every policy and every round of the curve scored once, nothing chosen "
        "on them). η is the share of returns that clear the net and land first in the "
        "opponent's half; intervals are 95 % (Wilson for one η, paired for a difference).",
        "",
        "## The world",
        "",
    ]
    lines += world_lines(run.get("world") or {}, run.get("params") or {})
    lab = run.get("lab") or {}
    if lab.get("lead") is None:
        window = f"{lab.get('n_points', '?')} frames"
    else:
        # A streaming window: every frame until the robot commits.
        window = (
            f"every frame until {1000 * lab['lead']:g} ms before the ball reaches the hitting "
            "plane; the pre-training streams alike, and fit and traditional use the stream-fit "
            "settings"
        )
    lines += [
        "",
        "The policies see only the camera's frames, the stroke log and the calibration; the "
        "camera settings they use are the lab's "
        f"({lab.get('rate_hz', '?')} Hz, {window}).",
        "",
        "## η on the test strokes",
        "",
        "| policy | η [95 % CI] | within 0.2 m | paper (§V-B) | landing mean x / y | "
        "paper mean x (§VI) | mean abs x | landing std x / y | net-height mean / std | "
        "mean reward | failures net / long / wide / short / no-hit |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in [q for q in POLICIES if q in by] + sorted(set(by) - set(POLICIES)):
        r = by[p]
        mean = r["landing_error_mean_m"] or [None, None]
        std = r["landing_error_std_m"] or [None, None]
        fails = " / ".join(str(r["failures"][k]) for k in FAILURE_NAMES)
        lines.append(
            f"| {p} | {_pct(r['eta'])}{_ci(r)} | {_pct(r.get('within_0_2_m'))} | "
            f"{paper_eta.get(p, '—')} | {_mm(mean[0])} / {_mm(mean[1])} | "
            f"{paper_x.get(p, '—')} | {_mm(mean_abs_x.get(p))} | {_mm(std[0])} / "
            f"{_mm(std[1])} | {_mm(r['net_height_error_mean_m'])} / "
            f"{_mm(r['net_height_error_std_m'])} | {r['mean_reward']:.3f} | {fails} |"
        )
    comparisons = run.get("comparisons") or {}
    final = by.get("drl-finetuned")
    lines += ["", "## The final policy", ""]
    if final is not None:
        lines.append(
            f"drl-finetuned is the round of highest validation η "
            f"({_pct(chosen.get('validation_eta'))} on the validation strokes, after "
            f"{chosen.get('strokes')} fine-tuning strokes"
            + ("; round 0 is the pre-trained policy itself" if chosen.get("strokes") == 0 else "")
            + f"). Its test η: {_pct(final['eta'])}{_ci(final)}."
        )
    for key in ("drl-finetuned vs drl-sim", "drl-finetuned vs fit", "drl-finetuned vs fit-racket"):
        if key in comparisons:
            a, b = key.split(" vs ")
            lines += ["", "- " + _comparison_sentence(comparisons[key], a, b)]
    near = comparisons.get("within 0.2 m: drl-finetuned vs drl-sim")
    if near is not None:
        lines += [
            "",
            "- Returns landing within 0.2 m of the target, "
            + _comparison_sentence(
                near, "drl-finetuned", "drl-sim", "landed within 0.2 m of the target"
            ),
        ]
    versus = comparisons.get("drl-finetuned vs drl-sim")
    if versus is not None:
        lines += [
            "",
            "Fine-tuning helps on these test strokes (η, paired)."
            if versus["a_better"]
            else "The paired comparison of η does not show that fine-tuning helps.",
        ]
    target = run.get("target") or {}
    if target:
        lines += [
            "",
            f"## Target: final test η ≥ {100 * target['eta']:.0f} % within "
            f"{target['strokes']} strokes, significantly above drl-sim and above fit",
            "",
            f"**{'Met' if target['met'] else 'Not met'}.** η ≥ target: "
            f"{'yes' if target['eta_reached'] else 'no'} ({_pct(target['final_eta'])}); "
            f"within the strokes: {'yes' if target['within_strokes'] else 'no'} "
            f"({target['final_strokes']}); significantly above drl-sim: "
            f"{'yes' if target['above_pretrained'] else 'no'}; above fit: "
            f"{'yes' if target['above_fit'] else 'no'}.",
        ]
    lines += [
        "",
        "## Learning curve",
        "",
        (
            f"The first {run.get('racket_strokes')} strokes calibrate the racket (stage "
            "`racket`: the pre-trained actor deploying with the racket calibrated on all "
            "strokes so far); each later round (stage `actor`) fine-tunes the pre-trained actor "
            "on the strokes played after the racket stage, with that racket. "
            if run.get("racket_strokes")
            else "Each round's policy fine-tuned on all strokes so far. "
        )
        + "Every round is scored on the validation strokes (used to choose) and once on the "
        "test strokes (reported, never used to choose).",
        "",
        "| fine-tuning strokes | stage | validation η | test η | test within 0.2 m | success "
        "of the round's exploring strokes | chosen |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in curve:
        lines.append(
            f"| {c['strokes']} | {c.get('stage', '—')} | {_pct(c.get('validation_eta'))} | "
            f"{_pct(c['eta'])} | {_pct(c.get('within_0_2_m'))} | {_pct(c['batch_success'])} | "
            f"{'✓' if c.get('chosen') else ''} |"
        )
    lines += [
        "",
        "In a lab every validation score needs new strokes: "
        f"{len(curve)} rounds × {run.get('validation_strokes')} validation strokes would be "
        f"{len(curve) * int(run.get('validation_strokes') or 0)} strokes beside the "
        f"{run.get('strokes')} fine-tuning strokes (the stand-in world replays the same "
        "validation balls for every round).",
    ]
    tuned = run.get("tuned_on")
    if tuned:
        lines += [
            "",
            f"Fine-tuning settings: {tuned}"
            + (
                "; that is the world reported here."
                if run.get("tuned_on_this_world")
                else "; not the world reported here."
            ),
        ]
    racket_tuned = run.get("racket_tuned_on")
    if racket_tuned:
        lines += [
            "",
            "The racket stage's default stroke count was chosen on seed "
            f"{racket_tuned['seed']} of {racket_tuned['world']} (benchmarks/"
            f"{racket_tuned['script']}: validation η of fit-racket); this run's seed is "
            f"{run.get('seed')}"
            + ("." if run.get("seed") != racket_tuned["seed"] else ", the tuning seed itself."),
        ]
    pair = comparisons.get("drl-parabolic vs traditional")
    lines += [
        "",
        "## The paper's comparison: DRL spin against a constant spin, both with the "
        "parabolic racket-motion module",
        "",
        f"The paper (§V-B) tested its DRL policy on {drl_p['strokes']} strokes "
        f"(η {100 * drl_p['eta']:.1f} %) and the traditional method, the racket motion control "
        f"module with a constant spin, on {trad_p['strokes']} (η {100 * trad_p['eta']:.1f} %). "
        "Here drl-parabolic is the final DRL policy's actor through the parabolic plan and "
        "traditional the constant spin through the same plan, both with the study's physics "
        "(not the racket calibration, which belongs to the aerodynamic plan), on the same test "
        "strokes.",
    ]
    if pair is not None:
        lines += ["", "- " + _comparison_sentence(pair, "drl-parabolic", "traditional")]
    if "traditional" in by:
        t = by["traditional"]["eta"]
        side = "above" if t > trad_p["eta"] else "at or below"
        lines += [
            "",
            f"traditional scores {_pct(t)} here, {side} the paper's "
            f"{100 * trad_p['eta']:.1f} %; drl-parabolic "
            f"{_pct(by['drl-parabolic']['eta'] if 'drl-parabolic' in by else None)} against "
            f"the paper's {100 * drl_p['eta']:.1f} %.",
        ]
    if diagnostics:
        lines += [
            "",
            "## What limits the DRL policy",
            "",
            "Its deploy function fed other hitting-plane states on the same test strokes; the "
            "encoder's mean hitting-plane error against the truth.",
            "",
            "| policy | η as deployed | true position + velocity, actor's spin | encoder's "
            "position + velocity, true spin | true state | encoder position error | encoder "
            "velocity error |",
            "|---|---|---|---|---|---|---|",
        ]
        for p, d in diagnostics.items():
            lines.append(
                f"| {p} | {_pct(d['eta_as_deployed'])} | "
                f"{_pct(d['eta_true_position_velocity'])} | {_pct(d['eta_true_spin'])} | "
                f"{_pct(d['eta_true_state'])} | {_mm(d['position_error_mean_m'])} mm | "
                f"{d['velocity_error_mean_m_s']:.2f} m/s |"
            )
    lines += [
        "",
        "## The policies",
        "",
        "- **traditional**: the trajectory fit's position and velocity with a constant spin "
        "(`spinback.control.policies.TraditionalPolicy`) and the parabolic plan.",
        "- **drl-sim**: the pre-trained policy; **drl-finetuned**: the final policy (above); "
        "**drl-parabolic**: the final policy's actor with the parabolic plan and the study's "
        "physics.",
        "- **fit**: a physics fit of position, velocity and spin to the frames, then the "
        "aerodynamic plan, with the study's physics.",
        *(
            [
                "- **fit-racket**: fit with the racket coefficients calibrated on the first "
                f"{run.get('racket_strokes')} fine-tuning strokes (below): what the stroke "
                "log's racket calibration gives without the DRL policy."
            ]
            if "fit-racket" in by
            else []
        ),
        "- **oracle**: the true hitting-plane state and the world's ball parameters "
        f"(aerodynamic model '{(run.get('world') or {}).get('ball', {}).get('aero', 'constant')}'"
        ")"
        + (
            "; it plans with a constant-e_r racket, so the rubber's speed law is unknown to it."
            if ((run.get("world") or {}).get("racket") or {}).get("e_r_slope")
            else "."
        ),
        "",
        "## Figures",
        "",
    ]
    lines += [f"![{Path(f).stem}]({f})" for f in figures]
    lines += _calibration_lines(run.get("calibration"))
    lines += _racket_lines(run.get("racket_calibration"), run.get("world") or {})
    lines += ["", "## How this run was made", ""]
    lines.append(f"- command: `{run.get('command', '?')}`")
    lines.append(f"- seed: {run.get('seed', '?')}")
    for key, label in (("wall_time_s", "wall time"), ("pretrain_time_s", "pre-training time")):
        value = run.get(key)
        if isinstance(value, int | float):
            lines.append(f"- {label}: {value:.0f} s")
    if run.get("checkpoint"):
        lines.append(f"- pre-trained run given: {run['checkpoint']}")
    lines.append(f"- machine: {run.get('machine', '?')}")
    for name, version in (run.get("versions") or {}).items():
        lines.append(f"- {name} {version}")
    return "\n".join(lines) + "\n"
