"""Where the replay's prediction error lies: before or after the bounce, along or across the flight.

Run: ``.venv/bin/python benchmarks/replay_error_parts.py [--lead 0.15]``.

For each shipped MPI data set, the constant model is calibrated (:func:`spinback.calibrate.
calibrate`) on the calibration half of the alternating split and the other half is replayed
through the stroke controller at ``--lead`` (:func:`spinback.experiments.replay.replay`, its
default window, noise and spin prior). For every scored recording it takes the error vector at
the evaluation frame (``ReplayRecord.error_xyz_m``: predicted minus recorded) and splits it
into its component along the recorded flight direction there (the tracker's velocity when the
recording has one, else the central difference of the positions) and the rest. A positive
along-track error puts the predicted ball ahead of the recorded one; divided by the recorded
speed it is the clock error that would explain it.

One line per data set goes to stdout: the recordings scored, the median error, the median of
the along-track and across-track parts and of the equivalent clock error, the share of
along-track errors that are ahead, and the range of the decision's time after the first bounce
(negative: the decision came before it, and the bounce is in the prediction). ``--per-record``
adds one line per recording.

``--hindsight S`` adds, per data set, what the model can do with the answer in hand: the
state and spin fitted (:func:`spinback.control.estimate.fit_flight_state`, the replay's σ and
spin prior) to every frame of the last S seconds up to and including the evaluation frame,
and the median distance of that fitted flight from the recorded positions at the last frames
(the evaluation frame first). A prediction cannot be expected to do better at the
evaluation frame than this fit through it.
"""

from __future__ import annotations

import argparse

import numpy as np

from spinback.calibrate import calibrate, load_datasets, split_alternating
from spinback.control.estimate import fit_flight_state, positions_at
from spinback.data import Trajectory, find_bounces
from spinback.experiments.replay import (
    RECORDED_NOISE,
    RECORDED_SPIN_RANGE,
    evaluation_frame,
    recording_name,
    replay,
)
from spinback.physics import BallParams


def _direction(trajectory: Trajectory, k: int) -> np.ndarray:
    """Unit flight direction and speed (m/s) at sample k."""
    if trajectory.velocities is not None:
        v = trajectory.velocities[k]
    else:
        lo, hi = max(k - 1, 0), min(k + 1, len(trajectory) - 1)
        v = (trajectory.positions[hi] - trajectory.positions[lo]) / (
            trajectory.t[hi] - trajectory.t[lo]
        )
    return v


def _hindsight(
    name: str, recordings: list[Trajectory], params: BallParams, span: float, last: int = 8
) -> None:
    """The fit through the evaluation frame (module docstring): its residuals at the end."""
    rows = []
    for tr in recordings:
        k = evaluation_frame(tr, params.r)
        seg = np.flatnonzero((tr.t >= tr.t[k] - span) & (tr.t <= tr.t[k]))
        if seg.size < last + 4:
            continue
        t, p = tr.t[seg], tr.positions[seg]
        sigma_w = RECORDED_SPIN_RANGE / np.sqrt(3.0)
        fit = fit_flight_state(t, p, params, noise=RECORDED_NOISE, spin_sigma=sigma_w)
        model = positions_at(fit.p0[None], fit.v0[None], fit.w[None], (t - t[0])[None], params)
        rows.append(np.linalg.norm(model[0] - p, axis=1)[::-1][:last])
    if not rows:
        print(f"{name}: no recording spans {span:g} s")
        return
    med = 1e3 * np.median(np.array(rows), axis=0)
    print(
        f"{name}: fitted through the last {span:g} s ({len(rows)} recordings), median distance"
        " to the recorded frames, the evaluation frame first: "
        + " ".join(f"{x:.1f}" for x in med)
        + " mm"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lead", type=float, default=0.15, help="decision lead, s")
    parser.add_argument("--per-record", action="store_true", help="one line per recording")
    parser.add_argument(
        "--hindsight", type=float, default=0.0, help="s, fit the last S s through the frame"
    )
    args = parser.parse_args()
    for name, recordings in load_datasets().items():
        cal_half, eval_half = split_alternating(recordings)
        params = calibrate(cal_half).params
        report = replay({name: eval_half}, params, lead=args.lead, leads=())
        by_name = {recording_name(t): t for t in eval_half}
        along, across, clock, total, after_bounce = [], [], [], [], []
        for rec in report.recordings:
            if rec.error_xyz_m is None or rec.decided_t_s is None:
                continue
            tr = by_name[rec.name]
            v = _direction(tr, evaluation_frame(tr, params.r))
            speed = float(np.linalg.norm(v))
            error = np.asarray(rec.error_xyz_m)
            a = float(error @ v) / speed
            along.append(a)
            across.append(float(np.linalg.norm(error - a * v / speed)))
            clock.append(a / speed)
            total.append(float(np.linalg.norm(error)))
            bounces = find_bounces(tr.t, tr.positions, contact_z=params.r)
            after = rec.decided_t_s - bounces[0].t if bounces else float("nan")
            after_bounce.append(after)
            if args.per_record:
                print(
                    f"  {rec.name}: {1e3 * total[-1]:.1f} mm, along {1e3 * a:+.1f} mm "
                    f"({1e3 * a / speed:+.1f} ms), across {1e3 * across[-1]:.1f} mm, "
                    f"decided {after:+.3f} s after the bounce"
                )
        if args.hindsight > 0:
            _hindsight(name, eval_half, params, args.hindsight)
        if not total:
            print(f"{name}: no recording scored")
            continue
        ahead = float(np.mean(np.asarray(along) > 0))
        print(
            f"{name}: {len(total)} recordings at lead {args.lead:g} s; median error "
            f"{1e3 * np.median(total):.1f} mm; median |along| {1e3 * np.median(np.abs(along)):.1f}"
            f" mm, across {1e3 * np.median(across):.1f} mm; median |clock error| "
            f"{1e3 * np.median(np.abs(clock)):.1f} ms; {100 * ahead:.0f} % ahead; decided "
            f"{np.nanmin(after_bounce):+.2f} to {np.nanmax(after_bounce):+.2f} s after the bounce"
        )


if __name__ == "__main__":
    main()
