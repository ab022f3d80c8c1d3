"""The Gymnasium observation of a one-stroke episode: its layout, its bounds and its values.

Two layouts (the tables of docs/env.md):

* **The paper's window** (``TaskConfig.lead`` None): the K = ``n_points`` observed positions
  row by row (x₀, y₀, z₀, x₁, …), m, 3K floats. Every frame is present (the env refuses
  dropped frames in this layout: a Gymnasium observation must be finite).
* **A streaming window** (``lead`` in s): every frame until ``lead`` seconds before the ball
  reaches the hitting plane, padded to a fixed K = :func:`window_frames` (the most frames any
  valid serve can give: its flight lasts at most ``ServeConfig.t_max``). Each frame is
  (x, y, z, seen), 4K floats: ``seen`` is 1 for a frame the camera delivered and 0 for a
  dropped frame or the padding past the decision, whose position is then (0, 0, 0). Frame k is
  at k·``obs_interval`` after the first, so the index is the timestamp.

Positions are clipped to x, y ∈ [−3, 3], z ∈ [−1, 3] m (no generated serve comes near these
bounds). With random targets (x_d, y_d, H_set) follow, m, within their ranges.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from spinback.env.episode import TaskBatch, TaskConfig
from spinback.env.observe import frames_before

__all__ = ["POSITION_HIGH", "POSITION_LOW", "observation_space", "observations", "window_frames"]

#: m, lower bounds of an observed position (x, y, z).
POSITION_LOW = np.array([-3.0, -3.0, -1.0])
#: m, upper bounds of an observed position (x, y, z).
POSITION_HIGH = np.array([3.0, 3.0, 3.0])


def window_frames(task: TaskConfig) -> int:
    """K, the frames per ball of the observation (module docstring).

    The paper's window: ``n_points``. A streaming window: the frames up to t_max − lead of
    the longest serve flight the serve settings allow (``task.serve.t_max``), so that every
    ball's window fits.

    Raises:
        ValueError: the lead leaves no frame at all.
    """
    if task.lead is None:
        return task.n_points
    k = int(
        frames_before(
            [task.serve.t_max], task.lead, interval=task.obs_interval, latency=task.latency
        )[0]
    )
    if k < 1:
        raise ValueError(
            f"lead={task.lead!r} s leaves no frame of a serve flight of at most "
            f"{task.serve.t_max} s (latency {task.latency} s)"
        )
    return k


def observation_space(task: TaskConfig) -> spaces.Box[np.float32]:
    """The float32 Box of one observation (module docstring), finite bounds."""
    k = window_frames(task)
    if task.lead is None:
        low = [np.tile(POSITION_LOW, k)]
        high = [np.tile(POSITION_HIGH, k)]
    else:
        low = [np.tile(np.append(POSITION_LOW, 0.0), k)]
        high = [np.tile(np.append(POSITION_HIGH, 1.0), k)]
    if task.target_mode == "random":
        low.append(
            np.array([task.target_x_range[0], task.target_y_range[0], task.net_height_range[0]])
        )
        high.append(
            np.array([task.target_x_range[1], task.target_y_range[1], task.net_height_range[1]])
        )
    return spaces.Box(
        low=np.concatenate(low).astype(np.float32),
        high=np.concatenate(high).astype(np.float32),
        dtype=np.float32,
    )


def observations(tasks: TaskBatch, task: TaskConfig) -> NDArray[np.float32]:
    """(N, D) float32 observations of a task batch drawn with ``task`` (module docstring).

    Raises:
        ValueError: a ball's window is longer than :func:`window_frames` (cannot happen for
            serves drawn with ``task``).
    """
    n = len(tasks)
    pos = np.clip(tasks.positions, POSITION_LOW, POSITION_HIGH)
    if task.lead is None:
        parts = [pos.reshape(n, -1)]
    else:
        k_max = window_frames(task)
        k = pos.shape[1]
        if k > k_max:
            raise ValueError(f"a window of {k} frames does not fit the observation's {k_max}")
        seen = np.all(np.isfinite(pos), axis=2)
        frames = np.zeros((n, k_max, 4))
        frames[:, :k, :3] = np.where(seen[:, :, None], pos, 0.0)
        frames[:, :k, 3] = seen
        parts = [frames.reshape(n, -1)]
    if task.target_mode == "random":
        parts.append(np.column_stack([tasks.target, tasks.net_height]))
    return np.concatenate(parts, axis=1).astype(np.float32)
