"""Recorded ball data: one trajectory format, readers of the real data sets, lab frames mapped
into the world frame of docs/physics.md §0, cleaning and segmenting at bounces.

Imports nothing else of spinback (it sits beside spinback.control). Nothing here writes files.
"""

from spinback.data.frames import (
    BALL_RADIUS,
    contact_heights,
    deepmind_frame,
    frame_from_dict,
    mpi_ballgun_frame,
    mpi_launcher_frame,
    read_frame,
)
from spinback.data.readers import (
    CSV_UNITS,
    FIXTURES,
    fixture_path,
    load_trajectories,
    read_csv,
    read_deepmind_states,
    read_mcap,
    read_mpi_ballgun_zip,
    read_mpi_hdf5,
    read_recording,
    trajectory_csv,
)
from spinback.data.ros import mcap_point_topics
from spinback.data.screen import (
    GROSS_OUTLIER_M,
    check_flight,
    drop_gross_outliers,
    gross_outliers,
)
from spinback.data.segment import (
    Bounce,
    dropout_mask,
    find_bounces,
    frame_steps,
    jump_index,
    per_frame_displacement,
    split_at_bounces,
)
from spinback.data.trajectory import WORLD, BallStates, DataError, FrameTransform, Trajectory

__all__ = [
    "BALL_RADIUS",
    "CSV_UNITS",
    "FIXTURES",
    "GROSS_OUTLIER_M",
    "WORLD",
    "BallStates",
    "Bounce",
    "DataError",
    "FrameTransform",
    "Trajectory",
    "check_flight",
    "contact_heights",
    "deepmind_frame",
    "drop_gross_outliers",
    "dropout_mask",
    "find_bounces",
    "fixture_path",
    "frame_from_dict",
    "frame_steps",
    "gross_outliers",
    "jump_index",
    "load_trajectories",
    "mcap_point_topics",
    "mpi_ballgun_frame",
    "mpi_launcher_frame",
    "per_frame_displacement",
    "read_csv",
    "read_deepmind_states",
    "read_frame",
    "read_mcap",
    "read_mpi_ballgun_zip",
    "read_mpi_hdf5",
    "read_recording",
    "split_at_bounces",
    "trajectory_csv",
]
