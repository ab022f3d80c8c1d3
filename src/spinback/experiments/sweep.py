"""Seed sweeps of the simulation study: train + evaluate every (group, seed) cell in parallel.

A cell is the study of one group with one seed, run by
:func:`spinback.experiments.reproduce.run_study` (the DRL policy trained as ``spinback train``,
then ``drl``, ``traditional``, ``fit`` and ``oracle`` on the seed's test balls), optionally
with the Stable-Baselines3 TD3 baseline on the same balls
(:func:`spinback.experiments.sb3_baseline.sb3_group`). The cells run as tasks of

* **Ray** (``backend="ray"``): a local Ray started for the sweep, or the cluster at
  ``address`` (``ray.init(address=...)``); nothing else changes. Every node needs spinback
  installed, and the cells' run folders are written at the same path on whichever node runs
  them (a shared filesystem keeps them together; the results come back to the driver anyway);
* **a process pool** (``backend="process"``, :class:`concurrent.futures.ProcessPoolExecutor`,
  spawned processes);
* **this process** (``backend="serial"``), one cell after the other.

``"auto"`` is Ray when it is installed, else the process pool. Each cell runs with the same
seed the same way under every backend, so the numbers do not depend on it.

The sweep folder::

    sweep.json                     the cells' settings (a sweep of other settings is refused)
    cells/<group>/seed-<s>.json    one finished cell: its results objects and training time
    cells/<group>/seed-<s>/        its run folders (study/, sb3/)
    results.json                   the aggregate over seeds per group and policy, and the cells
    report.md                      the aggregate table
    figures/sweep.png              η and the median landing error, mean ± 95 % CI

Every cell file is written atomically by the driver once the cell is done; re-running skips the
cells that have one, so an interrupted sweep resumes where it stopped (an interrupted cell's
training also resumes from its checkpoint). Adding seeds or groups to a finished sweep runs
only the new cells.

The aggregate is over seeds: mean and the 95 % confidence interval of the mean (Student t with
n − 1 degrees of freedom, half-width t·s/√n; none for one seed) of η and of the median landing
error of the successful returns (``landing_error_median_m``; seeds where none succeeded are
left out of that mean and counted).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy import stats

from spinback._util.checks import check_integers
from spinback._util.io import (
    atomic_write_text,
    check_output_folder,
    read_json,
    remove_stale_temporaries,
)
from spinback._util.lock import folder_lock
from spinback.env.groups import parse_group
from spinback.experiments.reproduce import POLICIES, StudyConfig, run_study
from spinback.experiments.run_info import (
    check_study_settings,
    machine_description,
    software_versions,
)
from spinback.physics import BallParams

__all__ = [
    "BACKENDS",
    "CI_LEVEL",
    "SweepConfig",
    "aggregate",
    "format_mean_ci",
    "parse_seeds",
    "resolve_backend",
    "run_cell",
    "run_sweep",
    "sweep_markdown",
]

#: Where the cells run (module docstring).
Backend = Literal["auto", "ray", "process", "serial"]
BACKENDS: tuple[str, ...] = ("auto", "ray", "process", "serial")
#: The confidence level of the intervals over seeds.
CI_LEVEL = 0.95
#: The aggregated metrics: results-object key → its name in the aggregate.
METRICS = {"eta": "eta", "landing_error_median_m": "landing_error_median_m"}

#: progress(event, cell, done, total): event "skip" (done earlier) or "done"; cell is
#: ``"<group> seed <s>"``; done of total cells.
Progress = Callable[[str, str, int, int], None]


@dataclass(frozen=True)
class SweepConfig:
    """Settings of one sweep.

    Attributes:
        groups: group names ``W-nx-ny-nz``.
        seeds: run seeds, one cell per group and seed.
        episodes: training episodes per cell (the paper: 50,000).
        test_episodes: test balls per cell and policy.
        train_overrides: TrainConfig fields to change (as ``StudyConfig.train_overrides``).
        sb3: also train and score the Stable-Baselines3 TD3 baseline (``sb3-td3``) per cell.
    """

    groups: tuple[str, ...]
    seeds: tuple[int, ...] = (0,)
    episodes: int = 50_000
    test_episodes: int = 1_000
    train_overrides: Mapping[str, Any] = field(default_factory=dict)
    sb3: bool = False

    def __post_init__(self) -> None:
        if not self.groups:
            raise ValueError("SweepConfig.groups must name at least one group")
        if not self.seeds:
            raise ValueError("SweepConfig.seeds must name at least one seed")
        groups = tuple(dict.fromkeys(parse_group(g).name for g in self.groups))
        object.__setattr__(self, "groups", groups)
        for s in self.seeds:
            if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0:
                raise ValueError(f"SweepConfig.seeds: a seed is an integer >= 0, got {s!r}")
        object.__setattr__(self, "seeds", tuple(dict.fromkeys(int(s) for s in self.seeds)))
        check_integers(self, ("episodes", "test_episodes"))
        object.__setattr__(self, "train_overrides", dict(self.train_overrides))
        self.study(self.groups[0], self.seeds[0])  # validates the overrides

    def study(self, group: str, seed: int) -> StudyConfig:
        """The study of one cell: one group, one seed, no streaming section."""
        return StudyConfig(
            groups=(group,),
            episodes=self.episodes,
            test_episodes=self.test_episodes,
            seed=seed,
            train_overrides=self.train_overrides,
            stream_lead=None,
            lead_curve=(),
        )

    def cell_settings(self) -> dict[str, Any]:
        """What every cell shares (a resumed or extended sweep must keep it)."""
        return {
            "episodes": self.episodes,
            "test_episodes": self.test_episodes,
            "train_overrides": self.train_overrides,
            "sb3": self.sb3,
        }

    @property
    def policies(self) -> tuple[str, ...]:
        """The policies of every cell, in report order."""
        return (*POLICIES, "sb3-td3") if self.sb3 else POLICIES


def parse_seeds(values: Iterable[str | int]) -> tuple[int, ...]:
    """Seeds from ``"0-9"``, ``"3"``, ``"0,2,5"`` or integers (ranges inclusive, in order).

    Raises:
        ValueError: a value that is none of these, or a range that runs backwards.
    """
    seeds: list[int] = []
    for value in values:
        for part in str(value).split(","):
            part = part.strip()
            match = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
            if not match:
                raise ValueError(f"seeds: {part!r} is not a seed (N) or a range (N-M)")
            lo = int(match.group(1))
            hi = int(match.group(2)) if match.group(2) is not None else lo
            if hi < lo:
                raise ValueError(f"seeds: the range {part!r} runs backwards")
            seeds.extend(range(lo, hi + 1))
    if not seeds:
        raise ValueError("seeds: give at least one seed")
    return tuple(dict.fromkeys(seeds))


def _cell_name(group: str, seed: int) -> str:
    return f"{group} seed {seed}"


def _cell_file(out: Path, group: str, seed: int) -> Path:
    return out / "cells" / group / f"seed-{seed}.json"


def run_cell(
    out: str, group: str, seed: int, config: SweepConfig, params: BallParams
) -> dict[str, Any]:
    """Run one cell into ``out/cells/<group>/seed-<seed>/`` (a Ray or pool task).

    Returns:
        ``{"group", "seed", "results": [results objects], "training_time_s": {policy: s},
        "wall_time_s"}``, JSON-ready.
    """
    t0 = time.perf_counter()
    folder = Path(out) / "cells" / group / f"seed-{seed}"
    study_dir = folder / "study"
    rows = run_study(
        study_dir,
        config.study(group, seed),
        params=params,
        command=f"spinback sweep (cell {_cell_name(group, seed)})",
    )
    study_run = read_json(study_dir / "results.json")["run"]
    training = {"drl": float(study_run["training_time_s"][group])}
    if config.sb3:
        from spinback.experiments.sb3_baseline import Sb3Config, sb3_group  # loads torch

        sb3 = Sb3Config(
            groups=(group,),
            episodes=config.episodes,
            test_episodes=config.test_episodes,
            seed=seed,
            train_overrides=config.train_overrides,
        )
        row, _, t_sb3 = sb3_group(folder / "sb3", group, sb3, params)
        rows = [*rows, row]
        training["sb3-td3"] = t_sb3
    return {
        "group": group,
        "seed": seed,
        "results": rows,
        "training_time_s": training,
        "wall_time_s": time.perf_counter() - t0,
    }


def _mean_ci(values: Sequence[float]) -> tuple[float | None, float | None]:
    """(mean, half-width of the two-sided :data:`CI_LEVEL` Student-t interval); None, None
    for no values; half-width None for one."""
    if not values:
        return None, None
    x = np.asarray(values, dtype=np.float64)
    mean = float(x.mean())
    if x.size < 2:
        return mean, None
    t = float(stats.t.ppf(0.5 + CI_LEVEL / 2, df=x.size - 1))
    return mean, t * float(x.std(ddof=1)) / math.sqrt(x.size)


def aggregate(cells: Sequence[Mapping[str, Any]], policies: Sequence[str]) -> list[dict[str, Any]]:
    """Mean ± 95 % CI over seeds, per group and policy, of η and the median landing error.

    Args:
        cells: finished cells (:func:`run_cell`'s payloads).
        policies: the policies, in output order.

    Returns:
        One row per (group, policy) in the cells' group order: ``group``, ``policy``,
        ``seeds`` (their list), and per metric ``<m>_mean``, ``<m>_ci95`` (half-width) and
        ``<m>_values`` (per seed, null where the metric is null); JSON-ready.
    """
    by_key: dict[tuple[str, str], list[tuple[int, dict[str, Any]]]] = {}
    groups: list[str] = []
    for cell in cells:
        if cell["group"] not in groups:
            groups.append(cell["group"])
        for row in cell["results"]:
            by_key.setdefault((cell["group"], row["policy"]), []).append((cell["seed"], row))
    out = []
    for group in groups:
        for policy in policies:
            found = sorted(by_key.get((group, policy), []), key=lambda item: item[0])
            if not found:
                continue
            entry: dict[str, Any] = {
                "group": group,
                "policy": policy,
                "seeds": [s for s, _ in found],
            }
            for key, name in METRICS.items():
                values = [row[key] for _, row in found]
                mean, ci = _mean_ci([v for v in values if v is not None])
                entry[f"{name}_mean"] = mean
                entry[f"{name}_ci95"] = ci
                entry[f"{name}_values"] = values
            out.append(entry)
    return out


def format_mean_ci(
    mean: float | None, ci: float | None, scale: float, unit: str, digits: int
) -> str:
    """``mean ± ci unit`` scaled (``—`` without a mean, no ``±`` without an interval)."""
    if mean is None:
        return "—"
    text = f"{scale * mean:.{digits}f}"
    if ci is not None:
        text += f" ± {scale * ci:.{digits}f}"
    return f"{text} {unit}"


def sweep_markdown(rows: Sequence[Mapping[str, Any]], run: Mapping[str, Any]) -> str:
    """The sweep's report: the aggregate table (one row per group and policy)."""
    lines = [
        "# Seed sweep of the simulation study",
        "",
        f"`{run['command']}`: {len(run['groups'])} group(s) × {len(run['seeds'])} seed(s) "
        f"({run['seeds_text']}), {run['episodes']} training episodes and "
        f"{run['test_episodes']} test balls per cell; backend {run['backend']}. "
        f"{run['machine']}.",
        "",
        f"Mean over seeds ± half-width of the {100 * CI_LEVEL:.0f} % confidence interval "
        "(Student t, n − 1 degrees of freedom; none with one seed). The median landing error "
        "is over the successful returns; *n* counts the seeds with any.",
        "",
        "| group | policy | seeds | η | median landing error | n |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        n_landing = sum(v is not None for v in r["landing_error_median_m_values"])
        eta = format_mean_ci(r["eta_mean"], r["eta_ci95"], 100, "%", 1)
        landing = format_mean_ci(
            r["landing_error_median_m_mean"], r["landing_error_median_m_ci95"], 1e3, "mm", 1
        )
        lines.append(
            f"| {r['group']} | {r['policy']} | {len(r['seeds'])} | {eta} | {landing} "
            f"| {n_landing} |"
        )
    lines += ["", "![η and median landing error over seeds](figures/sweep.png)", ""]
    return "\n".join(lines)


def _seeds_text(seeds: Sequence[int]) -> str:
    """``0-9`` for a run of consecutive seeds, else the list."""
    if len(seeds) > 1 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(str(s) for s in seeds)


def resolve_backend(backend: str, address: str | None) -> str:
    """The backend that will run: ``"auto"`` → Ray when installed, else the process pool.

    Raises:
        ValueError: an unknown backend, Ray asked for (or an address given) but not installed,
            or an address with a backend other than Ray.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    has_ray = importlib.util.find_spec("ray") is not None
    if address is not None:
        if backend not in ("auto", "ray"):
            raise ValueError(f"a Ray address needs the ray backend, not {backend!r}")
        backend = "ray"
    if backend == "auto":
        return "ray" if has_ray else "process"
    if backend == "ray" and not has_ray:
        raise ValueError("the ray backend needs Ray: pip install 'spinback[sweep]'")
    return backend


Todo = list[tuple[str, int]]
#: A finished cell's payload, or the error that stopped it.
Outcome = dict[str, Any] | Exception


def _run_serial(todo: Todo, args: tuple[str, SweepConfig, BallParams]) -> Iterator[Outcome]:
    out, config, params = args
    for group, seed in todo:
        try:
            yield run_cell(out, group, seed, config, params)
        except Exception as exc:
            yield exc


def _run_pool(
    todo: Todo, args: tuple[str, SweepConfig, BallParams], workers: int
) -> Iterator[Outcome]:
    out, config, params = args
    # Spawned, not forked: a fork of a process that has started numba's or torch's threads
    # can deadlock.
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(run_cell, out, g, s, config, params) for g, s in todo]
        for future in as_completed(futures):
            error = future.exception()
            yield error if isinstance(error, Exception) else future.result()


def _run_ray(
    todo: Todo, args: tuple[str, SweepConfig, BallParams], workers: int, address: str | None
) -> Iterator[Outcome]:
    import ray

    out, config, params = args
    started = not ray.is_initialized()
    if started:
        if address is None:
            path = os.environ.get("PYTHONPATH")
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                # A local Ray's workers find spinback where this process does.
                runtime_env={"env_vars": {"PYTHONPATH": path}} if path else None,
            )
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_cell)
        params_ref, config_ref = ray.put(params), ray.put(config)
        pending = [task.remote(out, g, s, config_ref, params_ref) for g, s in todo]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            try:
                yield ray.get(ready[0])
            except Exception as exc:  # a RayTaskError is also of the cell's error's type
                yield exc
    finally:
        if started:
            ray.shutdown()


def run_sweep(
    out: Path,
    config: SweepConfig,
    *,
    params: BallParams | None = None,
    backend: str = "auto",
    address: str | None = None,
    workers: int | None = None,
    command: str = "spinback sweep",
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) the sweep into ``out``; write results.json, report.md and the figure.

    Args:
        out: the sweep folder (module docstring).
        config: the sweep's settings.
        params: ball parameters of the simulated world (Table 1 by default).
        backend: ``"auto"``, ``"ray"``, ``"process"`` or ``"serial"``.
        address: a Ray cluster's address (``ray.init(address=...)``, e.g. ``"auto"`` or
            ``"ray://head:10001"``); None starts a local Ray.
        workers: cells at a time on a local backend (default: the CPU count; a cluster
            schedules by its own CPUs).
        command: the command line to record in the report.
        progress: called as cells finish.

    Returns:
        The aggregate rows (:func:`aggregate`).

    Raises:
        ValueError: the folder cannot be written, holds a sweep of other cell settings, or is
            in use; an unusable backend.
    """
    from spinback.experiments import figures  # the plotting library is imported only here

    out = Path(out).absolute()  # the tasks may run in other working directories
    check_output_folder(out, "the sweep folder")
    params = params or BallParams()
    used = resolve_backend(backend, address)
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers!r}")
    with folder_lock(out):
        remove_stale_temporaries(out)
        check_study_settings(out, {"sweep": config.cell_settings(), "params": params.to_dict()})
        t0 = time.perf_counter()
        cells: dict[tuple[str, int], dict[str, Any]] = {}
        todo: Todo = []
        total = len(config.groups) * len(config.seeds)
        for group in config.groups:
            for seed in config.seeds:
                path = _cell_file(out, group, seed)
                if path.exists():
                    cells[(group, seed)] = read_json(path)
                    if progress:
                        progress("skip", _cell_name(group, seed), len(cells), total)
                else:
                    todo.append((group, seed))

        args = (str(out), config, params)
        if not todo:
            outcomes: Iterable[Outcome] = ()
        elif used == "serial":
            outcomes = _run_serial(todo, args)
        elif used == "process":
            outcomes = _run_pool(todo, args, min(workers, len(todo)))
        else:
            outcomes = _run_ray(todo, args, workers, address)
        # Every cell that finishes is kept, also after another one failed: a re-run then
        # runs only the failed ones.
        errors: list[Exception] = []
        for outcome in outcomes:
            if isinstance(outcome, Exception):
                errors.append(outcome)
                continue
            key = (outcome["group"], int(outcome["seed"]))
            atomic_write_text(_cell_file(out, *key), json.dumps(outcome, indent=2) + "\n")
            cells[key] = outcome
            if progress:
                progress("done", _cell_name(*key), len(cells), total)
        if errors:
            raise errors[0]
        ordered = [cells[(g, s)] for g in config.groups for s in config.seeds]
        rows = aggregate(ordered, config.policies)
        run = {
            "command": command,
            "backend": used,
            "ray_address": address,
            "groups": list(config.groups),
            "seeds": list(config.seeds),
            "seeds_text": _seeds_text(config.seeds),
            **config.cell_settings(),
            "ci_level": CI_LEVEL,
            "cells_run": len(todo),
            "wall_time_s": time.perf_counter() - t0,
            "machine": machine_description(),
            "versions": software_versions(),
            "params": params.to_dict(),
        }
        (out / "figures").mkdir(exist_ok=True)
        figures.figure_sweep(rows, out / "figures" / "sweep.png")
        payload = {"run": run, "aggregate": rows, "cells": ordered}
        atomic_write_text(out / "results.json", json.dumps(payload, indent=2) + "\n")
        atomic_write_text(out / "report.md", sweep_markdown(rows, run))
    return rows
