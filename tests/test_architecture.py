"""The import direction of docs/architecture.md, read from the source with ``ast``.

Every import statement counts, also those inside functions and under ``TYPE_CHECKING``: a
lazy import still ties the packages together.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
ROOT = SRC / "spinback"

#: Rank of each package: a module may import its own package and packages of lower rank.
#: ``data`` and ``calibrate`` stand beside ``control``.
RANK = {
    "_util": 0,
    "physics": 1,
    "control": 2,
    "data": 2,
    "calibrate": 2,
    "env": 3,
    "reality": 4,
    "learning": 5,
    "experiments": 6,
    "cli": 7,
}

#: Imports between packages of the same rank that are allowed (importer, imported):
#: calibration reads recordings (data) and fits their states with control's estimator.
SIDEWAYS = {("calibrate", "data"), ("calibrate", "control")}

#: What spinback/__init__.py may import, lazily, to re-export it.
LAZY_TOP_LEVEL = {"spinback.control.controller.StrokeController"}

#: The only package that may import torch.
TORCH_PACKAGE = "learning"

#: The only modules that may import matplotlib: the studies' figures, and the env's pictures
#: of its render modes (the env sits below experiments; it imports matplotlib lazily).
MATPLOTLIB_MODULES = ("spinback.experiments.figures", "spinback.env.render")

#: The only module that may import plotly (the [viewer] extra; lazily, inside its functions).
PLOTLY_MODULES = ("spinback.experiments.viewer",)

#: The only modules that may import Stable-Baselines3 (an optional extra that loads torch): the
#: VecEnv adapter and the TD3 baseline built on it.
SB3_MODULES = ("spinback.env.sb3", "spinback.experiments.sb3_baseline")


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> list[tuple[str, Path]]:
    return sorted((_module_name(p), p) for p in ROOT.rglob("*.py"))


def _imports(name: str, path: Path) -> Iterator[tuple[str, int]]:
    """(imported name, line) of every import in the file, relative ones resolved.

    ``from a.b import c`` gives ``a.b.c``: c may be a module (``from spinback import env``).
    """
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                yield f"{target}.{alias.name}", node.lineno


def _package(module: str) -> str | None:
    """The spinback package of an imported name (``spinback.physics.flight`` → ``physics``).

    ``""`` for spinback itself and the names of its ``__init__`` (``spinback.__version__``);
    None outside spinback.
    """
    parts = module.split(".")
    if parts[0] != "spinback":
        return None
    return parts[1] if len(parts) > 1 and (ROOT / parts[1]).is_dir() else ""


MODULES = _modules()


def test_every_module_is_in_a_ranked_package() -> None:
    assert len(MODULES) > 50
    for name, _ in MODULES:
        package = _package(name)
        assert package == "" or package in RANK, f"{name}: package {package!r} has no rank"


@pytest.mark.parametrize("name,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_go_one_way(name: str, path: Path) -> None:
    # ``python -m spinback`` runs the command line: spinback/__main__.py stands with cli.
    own = "cli" if name == "spinback.__main__" else _package(name)
    bad = []
    for target, line in _imports(name, path):
        other = _package(target)
        if other is None:
            continue
        if own == "":
            # spinback/__init__.py registers the Gymnasium env by strings and imports nothing
            # of ours, so that `import spinback` stays light; its lazy __getattr__ may import
            # the controller it re-exports (on first use of spinback.StrokeController).
            if target not in LAZY_TOP_LEVEL:
                bad.append(f"line {line}: {target}")
        elif other == "" or other == own:
            continue
        elif other not in RANK:
            bad.append(f"line {line}: {target} (unknown package)")
        elif RANK[other] > RANK[own] or (RANK[other] == RANK[own] and (own, other) not in SIDEWAYS):
            bad.append(f"line {line}: {target} ({other} is not below {own})")
    assert not bad, f"{name} imports against the direction: " + "; ".join(bad)


@pytest.mark.parametrize("name,path", MODULES, ids=[m for m, _ in MODULES])
def test_torch_and_matplotlib_stay_in_their_place(name: str, path: Path) -> None:
    for target, line in _imports(name, path):
        top = target.split(".")[0]
        if top == "torch":
            assert _package(name) == TORCH_PACKAGE, f"{name}:{line} imports torch"
        if top == "matplotlib":
            assert name in MATPLOTLIB_MODULES, f"{name}:{line} imports matplotlib"
        if top == "stable_baselines3":
            assert name in SB3_MODULES, f"{name}:{line} imports stable_baselines3"
        if top == "plotly":
            assert name in PLOTLY_MODULES, f"{name}:{line} imports plotly"


def test_the_check_sees_lazy_and_relative_imports(tmp_path: Path) -> None:
    fake = tmp_path / "src" / "spinback" / "physics" / "flight.py"
    fake.parent.mkdir(parents=True)
    fake.write_text(
        "from . import params\n"
        "from ..control import planner\n"
        "def f():\n"
        "    import torch\n"
        "    from spinback.env.gym import ReturnBallEnv\n"
    )
    found = {t for t, _ in _imports("spinback.physics.flight", fake)}
    assert found == {
        "spinback.physics.params",
        "spinback.control.planner",
        "torch",
        "spinback.env.gym.ReturnBallEnv",
    }
    assert _package("spinback.env.gym.ReturnBallEnv") == "env"
    assert _package("spinback.__version__") == "" and _package("numpy.linalg") is None
