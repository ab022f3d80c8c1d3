"""spinback: return spinning table-tennis balls to a chosen landing point.

Subpackages: ``physics`` (ball flight and impacts), ``control`` (planners, inverse racket solver,
estimation, non-learning policies), ``env`` (serves, observations, episodes, rewards, Gymnasium),
``learning`` (the paper's LSTM + twin-critic learner; needs torch), ``data`` and ``calibrate``
(recorded trajectories), ``experiments`` and ``cli``.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
