"""Project-wide helpers below every package: atomic file writes and JSON reading (``io``),
field checks of the config dataclasses (``checks``), the named seed streams (``seeds``),
numba's decorators for the kernels without importing numba when its JIT is off (``jit``).

Imports nothing else of spinback.
"""
