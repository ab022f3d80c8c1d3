"""How far a recording's last frames can be trusted: the noise about the path and along it.

Run: ``.venv/bin/python benchmarks/recording_tail.py [--last 12]``.

``spinback replay`` scores its prediction against the recorded position at each recording's
evaluation frame (:func:`spinback.calibrate.lead.evaluation_frame`): the last frame of the free
flight after the first bounce. That truth is a measurement. This script measures, on the
shipped MPI data, how much scatter the measurement carries there, and of which kind, without
any flight model: a model's own error would otherwise count as noise.

For every recording with a first bounce and at least ``--min-frames`` frames after it, the
frames from the third after the bounce to the evaluation frame are fitted by a polynomial of
degree ``--degree`` per axis in time (a free flight, drag and Magnus included, is smooth in
time; on the shipped data degree 4 and 5 give figures within 0.15 mm of each other). Each
frame's residual is split along the fitted flight direction there and across it:

* **across the path**: a time stamp that is off moves the point along the path, never off it,
  so this part is the position noise of the tracker alone;
* **along the path**: the position noise plus the error of the frame's time stamp times the
  speed.

It prints, per data set, the median over recordings of the RMS of each part over the middle of
the flight (from a third of the frames to ``--last`` before the end) and over the last
``--last`` frames. For recordings without time stamps (``Trajectory.nominal_dt`` set: the
ball gun, whose steps are counted in camera frames by :func:`spinback.data.segment.frame_steps`)
it also prints how well each step's count is determined: the mean distance of |Δp| / (the
running median of the displacement per frame) from the whole number of frames it was given,
the share of steps more than 0.4 frames from it (their count is close to a coin toss, and a
wrong count shifts every later time stamp by a frame), and the share given 3 frames or more,
over the first 40 % of the steps, the middle, and the last 25; then how many recordings have
at least one such step in the ``--lead`` s before their evaluation frame (the span a replay's
prediction crosses), and the median speed there (one frame of time is that speed × the frame
period along the path).

``--model`` adds, per data set, what a flight model makes of the same end: the constant model
calibrated on the calibration half of the alternating split (as ``replay_error_parts.py``),
fitted (:func:`spinback.control.estimate.fit_flight_state`, the replay's σ and spin prior)
through the last ``--span`` s up to each evaluation-half recording's evaluation frame, and its
median distance from the recorded position there: on the recording's clock; with a clock
factor of the recording's own (the best fit over :data:`CLOCK_FACTORS`); with a drag factor of
its own (:data:`DRAG_FACTORS`); and, for comparison, a quadratic in time (free acceleration,
nine parameters as the model's) through the same frames. The best factors' 10th-90th
percentiles are printed too.

``--replay JSON`` (a ``spinback replay --json`` file of recordings without time stamps) splits
that replay's errors by whether the recording has an ambiguous step in the ``--lead`` s before
its evaluation frame, and prints the median error of each part.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from spinback.calibrate import calibrate, load_datasets, split_alternating
from spinback.calibrate.lead import RECORDED_NOISE, evaluation_frame, recording_name
from spinback.control.estimate import RECORDED_SPIN_RANGE, fit_flight_state, positions_at
from spinback.data import Trajectory, find_bounces
from spinback.data.segment import per_frame_displacement
from spinback.physics import BallParams

#: steps at the end of a recording counted as its last part for the frame-count statistics
LAST_STEPS = 25
#: frames from a whole count beyond which a step's count is called ambiguous
AMBIGUOUS = 0.4
#: the clock factors (time × factor) and drag factors (C_d × factor) ``--model`` tries
CLOCK_FACTORS = np.linspace(0.94, 1.06, 13)
DRAG_FACTORS = np.array([0.6, 0.8, 1.0, 1.2, 1.4])


def tail_residuals(
    trajectory: Trajectory, *, degree: int, min_frames: int, r: float = 0.02
) -> tuple[np.ndarray, np.ndarray] | None:
    """Along- and across-path residuals (m) of the free flight after the first bounce.

    Returns:
        ``(along, across)``, each (K,) over the frames from the third after the bounce to the
        evaluation frame, or None when the recording has no bounce or fewer than
        ``min_frames`` such frames.
    """
    bounces = find_bounces(trajectory.t, trajectory.positions, contact_z=r)
    if not bounces:
        return None
    after = np.flatnonzero(trajectory.t > bounces[0].t)
    k = evaluation_frame(trajectory, r)
    if after.size == 0:
        return None
    seg = slice(int(after[0]) + 2, k + 1)
    t, p = trajectory.t[seg], trajectory.positions[seg]
    if t.size < min_frames:
        return None
    s = (t - t.mean()) / np.ptp(t)
    coef = np.polynomial.polynomial.polyfit(s, p, degree)  # (degree + 1, 3)
    fitted = np.polynomial.polynomial.polyval(s, coef).T  # (K, 3)
    direction = np.polynomial.polynomial.polyval(s, np.polynomial.polynomial.polyder(coef)).T
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    residual = p - fitted
    along = np.einsum("ij,ij->i", residual, direction)
    across = np.linalg.norm(residual - along[:, None] * direction, axis=1)
    return along, across


def count_ambiguity(trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Per step of a recording without time stamps: how far its |Δp| is from a whole number of
    frames (in frames, against :func:`~spinback.data.segment.per_frame_displacement`), and the
    frames it was given."""
    assert trajectory.nominal_dt is not None
    steps = np.rint(np.diff(trajectory.t) / trajectory.nominal_dt)
    ds = np.linalg.norm(np.diff(trajectory.positions, axis=0), axis=1)
    return np.abs(ds / per_frame_displacement(ds, steps) - steps), steps


def ambiguous_before(trajectory: Trajectory, gap: np.ndarray, k: int, lead: float) -> bool:
    """Whether a step of the ``lead`` s before frame ``k`` is more than :data:`AMBIGUOUS`
    frames from its count (``gap``: :func:`count_ambiguity`'s first array)."""
    t = trajectory.t
    span = (t[1:] <= t[k]) & (t[1:] > t[k] - lead)
    return bool(np.any(gap[span] > AMBIGUOUS))


def _model_fit(
    t: np.ndarray, p: np.ndarray, params: BallParams, clock: float = 1.0
) -> tuple[float, float]:
    """The model fitted to (t · clock, p): its RMS distance over the frames and at the last, m."""
    tc = (t - t[0]) * clock
    fit = fit_flight_state(
        tc, p, params, noise=RECORDED_NOISE, spin_sigma=RECORDED_SPIN_RANGE / np.sqrt(3.0)
    )
    model = positions_at(fit.p0[None], fit.v0[None], fit.w[None], tc[None], params)[0]
    distance = np.linalg.norm(model - p, axis=1)
    return _rms(distance), float(distance[-1])


def model_through_end(name: str, recordings: list[Trajectory], span: float) -> None:
    """The ``--model`` section (module docstring) for one data set."""
    cal_half, eval_half = split_alternating(recordings)
    params = calibrate(cal_half).params
    at_clock, own_clock, own_drag, quadratic = [], [], [], []
    clocks, drags = [], []
    for tr in eval_half:
        k = evaluation_frame(tr, params.r)
        seg = np.flatnonzero((tr.t >= tr.t[k] - span) & (tr.t <= tr.t[k]))
        if seg.size < 8:
            continue
        t, p = tr.t[seg], tr.positions[seg]
        as_recorded = _model_fit(t, p, params)  # factor 1 of both searches
        at_clock.append(as_recorded[1])
        by_clock = [as_recorded if c == 1.0 else _model_fit(t, p, params, c) for c in CLOCK_FACTORS]
        i = int(np.argmin([rms for rms, _ in by_clock]))
        own_clock.append(by_clock[i][1])
        clocks.append(float(CLOCK_FACTORS[i]))
        by_drag = [
            as_recorded
            if f == 1.0
            else _model_fit(t, p, dataclasses.replace(params, C_d=params.C_d * f))
            for f in DRAG_FACTORS
        ]
        j = int(np.argmin([rms for rms, _ in by_drag]))
        own_drag.append(by_drag[j][1])
        drags.append(float(DRAG_FACTORS[j]))
        s = (t - t.mean()) / np.ptp(t)
        coef = np.polynomial.polynomial.polyfit(s, p, 2)
        quadratic.append(
            float(np.linalg.norm(np.polynomial.polynomial.polyval(s[-1], coef) - p[-1]))
        )
    if not at_clock:
        print(f"{name}: no evaluation-half recording spans {span:g} s")
        return
    med = [1e3 * float(np.median(x)) for x in (at_clock, own_clock, own_drag, quadratic)]
    c10, c90 = np.percentile(clocks, [10, 90])
    d10, d90 = np.percentile(drags, [10, 90])
    print(
        f"{name}: the constant model fitted through the last {span:g} s of {len(at_clock)}"
        f" evaluation-half recordings, median distance at the evaluation frame: {med[0]:.1f} mm"
        f" on the recordings' clock, {med[1]:.1f} mm with a clock factor of each recording's own"
        f" (10th-90th percentile {c10:.2f}-{c90:.2f} of {CLOCK_FACTORS[0]:.2f}-"
        f"{CLOCK_FACTORS[-1]:.2f}), {med[2]:.1f} mm with a drag factor of its own ({d10:.1f}-"
        f"{d90:.1f} of {DRAG_FACTORS[0]:.1f}-{DRAG_FACTORS[-1]:.1f}); a quadratic in time"
        f" {med[3]:.1f} mm"
    )


def split_replay(path: Path, recordings: list[Trajectory], lead: float) -> None:
    """The ``--replay`` section (module docstring)."""
    by_name = {recording_name(tr): tr for tr in recordings if tr.nominal_dt is not None}
    parts: dict[bool, list[float]] = {False: [], True: []}
    for record in json.loads(path.read_text())["recordings"]:
        tr = by_name.get(record["name"])
        if tr is not None and record["error_m"] is not None:
            gap, _ = count_ambiguity(tr)
            ambiguous = ambiguous_before(tr, gap, evaluation_frame(tr), lead)
            parts[ambiguous].append(float(record["error_m"]))
    if not parts[False] and not parts[True]:
        print(f"{path}: no scored recording of these data sets without time stamps")
        return
    print(
        f"{path}: median error {_median_mm(parts[False])} over the {len(parts[False])} scored"
        f" recordings without an ambiguous step in the {lead:g} s before their evaluation"
        f" frame, {_median_mm(parts[True])} over the {len(parts[True])} with one"
    )


def _median_mm(x: list[float]) -> str:
    return f"{1e3 * float(np.median(x)):.1f} mm" if x else "-"


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--last", type=int, default=12, help="frames at the end")
    parser.add_argument("--degree", type=int, default=5, help="polynomial degree per axis")
    parser.add_argument("--min-frames", type=int, default=45, help="frames after the bounce")
    parser.add_argument("--lead", type=float, default=0.15, help="s before the evaluation frame")
    parser.add_argument("--model", action="store_true", help="fit the constant model too")
    parser.add_argument("--span", type=float, default=0.3, help="s, --model's fitted span")
    parser.add_argument("--replay", type=Path, help="a spinback replay --json file to split")
    args = parser.parse_args()
    for name, recordings in load_datasets().items():
        if args.model:
            model_through_end(name, recordings, args.span)
        parts: dict[str, list[float]] = {"along mid": [], "along last": [], "across mid": []}
        parts["across last"] = []
        for tr in recordings:
            res = tail_residuals(tr, degree=args.degree, min_frames=args.min_frames)
            if res is None:
                continue
            along, across = res
            n = along.size
            mid = slice(n // 3, n - args.last)
            last = slice(n - args.last, n)
            parts["along mid"].append(_rms(along[mid]))
            parts["along last"].append(_rms(along[last]))
            parts["across mid"].append(_rms(across[mid]))
            parts["across last"].append(_rms(across[last]))
        count = len(parts["along mid"])
        if not count:
            print(f"{name}: no recording has {args.min_frames} frames after its bounce")
            continue
        med = {key: 1e3 * float(np.median(v)) for key, v in parts.items()}
        print(
            f"{name}: {count} recordings; RMS residual about a degree-{args.degree} fit of the"
            f" flight after the bounce, median over recordings: across the path"
            f" {med['across mid']:.2f} mm in the middle, {med['across last']:.2f} mm over the"
            f" last {args.last} frames; along it {med['along mid']:.2f} /"
            f" {med['along last']:.2f} mm"
        )
        untimed = [tr for tr in recordings if tr.nominal_dt is not None and len(tr) > LAST_STEPS]
        if not untimed:
            continue
        regions: dict[str, tuple[list[float], list[bool]]] = {
            "first 40 %": ([], []),
            "middle": ([], []),
            f"last {LAST_STEPS}": ([], []),
        }
        crossed, speeds = 0, []
        for tr in untimed:
            gap, steps = count_ambiguity(tr)
            k = evaluation_frame(tr)
            crossed += ambiguous_before(tr, gap, k, args.lead)
            if tr.velocities is not None:
                speeds.append(float(np.linalg.norm(tr.velocities[k])))
            m = steps.size
            cuts = (slice(0, int(0.4 * m)), slice(int(0.4 * m), m - LAST_STEPS))
            for (off, big), sl in zip(
                regions.values(), (*cuts, slice(m - LAST_STEPS, m)), strict=True
            ):
                off.extend(gap[sl])
                big.extend(steps[sl] >= 3)
        print(
            f"{name}: {len(untimed)} recordings without time stamps; distance of each step from"
            f" its whole number of frames (mean, frames), steps more than {AMBIGUOUS} frames from"
            " it, and steps of 3 frames or more: "
            + "; ".join(
                f"{key} {np.mean(off):.3f}, {100 * np.mean(np.asarray(off) > AMBIGUOUS):.1f} %,"
                f" {100 * np.mean(big):.1f} %"
                for key, (off, big) in regions.items()
            )
        )
        period = untimed[0].nominal_dt
        speed = float(np.median(speeds)) if speeds else float("nan")
        print(
            f"{name}: {crossed} of {len(untimed)} recordings have such a step in the"
            f" {args.lead:g} s before their evaluation frame; the tracker's speed there is"
            f" {speed:.2f} m/s median, so one frame ({1e3 * period:.2f} ms) is"
            f" {1e3 * speed * period:.0f} mm along the path"
        )
        if args.replay is not None:
            split_replay(args.replay, recordings, args.lead)


if __name__ == "__main__":
    main()
