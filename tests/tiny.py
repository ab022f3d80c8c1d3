"""One small but real training setting shared by the tests that need a trained run."""

from __future__ import annotations

#: TrainConfig fields of a tiny pre-training: a reduced encoder and a few hundred episodes.
TINY_TRAIN = {
    "encoder_samples": 1500,
    "encoder_holdout": 200,
    "encoder_steps": 60,
    "encoder_head_steps": 60,
    "episodes_per_batch": 100,
    "updates_per_batch": 20,
    "warmup_episodes": 100,
    "log_window": 100,
    "checkpoint_every": 100,
}
