"""Wall time of one group's training, phase by phase, for each encoder.

Run: ``.venv/bin/python benchmarks/bench_training.py [--group 300-2-2-5] [--episodes 50000]
[--encoders physics paper] [--lead 0.15 [--stream-episodes N]]`` (``make bench`` runs the
physics learner at the paper's 50,000 episodes). Each run trains in a fresh temporary folder
as ``spinback reproduce`` trains it: the physics learner with the study's configuration
(``StudyConfig.train_config``: with ``--lead``, the streaming section's learner, half of
``--episodes`` unless ``--stream-episodes`` says otherwise), the paper's with
``TrainConfig.paper()``; and prints the seconds of the encoder's data (serves, fits), its
pre-training and the agent's episodes and updates, from the run's own ``result.json`` and
``encoder.json``.

The machine may be shared: the ratios between runs of one call are what to read.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from spinback.experiments.reproduce import StudyConfig
from spinback.learning.config import TrainConfig
from spinback.learning.train import train


def _config(
    encoder: str, group: str, episodes: int, lead: float | None, stream_episodes: int | None
) -> TrainConfig:
    if encoder == "paper":
        return TrainConfig.paper(group=group, episodes=episodes)
    study = StudyConfig(groups=(group,), episodes=episodes, stream_episodes=stream_episodes)
    return study.train_config(group, lead=lead)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--group", default="300-2-2-5")
    parser.add_argument("--episodes", type=int, default=50_000)
    parser.add_argument("--encoders", nargs="+", default=["physics"], choices=["physics", "paper"])
    parser.add_argument("--lead", type=float, default=None, help="streaming window (physics)")
    parser.add_argument("--stream-episodes", type=int, default=None, help="with --lead")
    args = parser.parse_args()
    print(f"training {args.group}, lead {args.lead}")
    print("encoder  | episodes | data s | pre-training s | agent s | total s")
    for encoder in args.encoders:
        lead = args.lead if encoder == "physics" else None
        config = _config(encoder, args.group, args.episodes, lead, args.stream_episodes)
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            result = train(config, Path(tmp) / "run")
            total = time.perf_counter() - start
            info = json.loads((Path(tmp) / "run" / "encoder.json").read_text())
        print(
            f"{encoder:8s} | {config.episodes:8d} | {info['data_s']:6.1f} | "
            f"{info['train_s']:14.1f} | "
            f"{result.wall_s['agent']:7.1f} | {total:7.1f}"
        )


if __name__ == "__main__":
    main()
