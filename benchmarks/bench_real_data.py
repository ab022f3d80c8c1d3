"""Prediction on real balls: bounce-point error from the first 20 points, per data set and class.

Run: ``.venv/bin/python benchmarks/bench_real_data.py [--points 20] [--data PATH ...]
[--no-encoder] [--seed 0] [--out runs/bench_real_data]`` (or ``make bench``; the same as
``spinback validate``).

Data: by default the copies shipped in ``spinback/data/fixtures`` (the four MPI launcher HDF5
files; the 97-recording subset of the MPI ball-gun zip). Per data set, recordings alternate
between calibration (even index within each class of each file) and evaluation (odd). Printed:
the calibrated coefficients ± 1σ beside Table 1 and published values, and the median / p95
bounce-point error (mm) of the calibrated, per-class, Table 1, no-spin and constant-velocity
predictions (see ``spinback.calibrate.validate``) and of the LSTM encoder pre-trained on flights
simulated from each calibration half (``spinback.learning.bounce``). The report JSON and the
markdown tables are written under ``--out``. Takes about a minute on two cores.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from spinback.calibrate import coefficients_markdown, errors_markdown, load_datasets, validate
from spinback.learning.bounce import BounceEncoderConfig, EncoderBouncePredictor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20)
    ap.add_argument("--data", nargs="*", default=None, help="files or folders (default: shipped)")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_real_data"))
    ap.add_argument("--no-encoder", action="store_true", help="leave the LSTM encoder out")
    ap.add_argument("--seed", type=int, default=0, help="seeds the encoder's flights and weights")
    args = ap.parse_args()
    predictors = {}
    if not args.no_encoder:
        predictors["encoder"] = EncoderBouncePredictor(BounceEncoderConfig(seed=args.seed))
    t0 = time.perf_counter()
    report = validate(load_datasets(args.data), points=args.points, predictors=predictors)
    elapsed = time.perf_counter() - t0
    tables = coefficients_markdown(report) + "\n" + errors_markdown(report)
    print(tables)
    print(
        f"split: {report.split}; test recordings {report.n_test}, "
        f"without a recorded bounce {report.skipped}; {elapsed:.0f} s"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "report.json").write_text(json.dumps(report.to_dict(), indent=2) + "\n")
    (args.out / "tables.md").write_text(tables)
    print(f"written to {args.out}/report.json and tables.md")


if __name__ == "__main__":
    main()
