"""spinback: return spinning table-tennis balls to a chosen landing point.

Subpackages: ``physics`` (ball flight and impacts), ``control`` (planners, inverse racket solver,
estimation, non-learning policies), ``env`` (serves, observations, episodes, rewards, Gymnasium),
``learning`` (the paper's LSTM + twin-critic learner; needs torch), ``data`` and ``calibrate``
(recorded trajectories), ``experiments`` and ``cli``.
"""

import sys
from typing import Any

__version__ = "0.1.0"

__all__ = ["StrokeController", "__version__"]


# Gymnasium registration: `import spinback; gym.make("spinback/ReturnBall-v0")`. The entry points
# are strings, so nothing of spinback.env is imported until an env is made. One-step episodes:
# no max_episode_steps. gymnasium itself (and numpy with it, ~0.3 s) is imported only by whoever
# uses it: spinback registers at once when it is already imported, else right after it is.


def _register_env() -> None:
    from gymnasium.envs.registration import register, registry

    if "spinback/ReturnBall-v0" not in registry:
        register(
            id="spinback/ReturnBall-v0",
            entry_point="spinback.env.gym:ReturnBallEnv",
            vector_entry_point="spinback.env.gym:ReturnBallVectorEnv",
        )


class _RegisterAfterGymnasium:
    """Finds nothing itself: it lets ``import gymnasium`` run, then registers the env.

    A meta path finder by its ``find_spec`` alone: subclassing ``importlib.abc.MetaPathFinder``
    would import ``importlib.abc`` (and ``importlib.resources``, ``tempfile``, ...), a tenth of
    a second of every ``spinback`` command's start.
    """

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "gymnasium":
            return None
        import importlib.util

        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_and_register(module: Any) -> None:
            exec_module(module)
            _register_env()

        spec.loader.exec_module = exec_and_register  # type: ignore[method-assign]
        return spec


if "gymnasium" in sys.modules:
    _register_env()
elif not any(isinstance(f, _RegisterAfterGymnasium) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterAfterGymnasium())


def __getattr__(name: str) -> Any:
    """``spinback.StrokeController``, imported on first use: ``import spinback`` stays light."""
    if name == "StrokeController":
        from spinback.control.controller import StrokeController

        return StrokeController
    raise AttributeError(f"module 'spinback' has no attribute {name!r}")
