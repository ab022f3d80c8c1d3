"""The physics, control and environment core import without torch (torch lives in learning/)."""

from __future__ import annotations

import subprocess
import sys


def test_core_imports_without_torch() -> None:
    code = (
        "import sys\n"
        "import spinback, spinback.physics, spinback.control, spinback.env, spinback.data\n"
        "import spinback.control.policies, spinback.experiments.evaluate\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_gymnasium_registration_on_import() -> None:
    import gymnasium as gym

    import spinback  # noqa: F401

    assert "spinback/ReturnBall-v0" in gym.registry
