"""Faults: ``spinback train`` killed at several moments and resumed, a second process on the same
folder, malformed run folders, mixed or half-written results, the drl run's own world."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from spinback._util import manifest
from spinback._util.lock import FolderInUseError
from spinback.cli.main import app
from spinback.learning.config import TrainConfig
from spinback.learning.encoder import TrajectoryEncoder, pretrain_encoder
from spinback.learning.nets import build
from spinback.learning.policy import load_state, save_state
from spinback.learning.train import _CHECKPOINT_FORMAT, train
from spinback.physics import BallParams
from tests.tiny import TINY_TRAIN

SETTINGS = {**TINY_TRAIN, "group": "100-0-0-0", "episodes": 300, "seed": 3}
CONFIG = TrainConfig.from_dict(SETTINGS)
PARAMS = BallParams(C_d=0.3)  # not Table 1: evaluate must fly the run's own world


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("faults")
    (root / "tiny.json").write_text(json.dumps(SETTINGS))
    PARAMS.save(root / "params.json")
    BallParams().save(root / "table1.json")
    train(CONFIG, root / "ref", params=PARAMS)
    return {"root": root, "ref": root / "ref"}


def _same_run(a: Path, b: Path) -> None:
    """Two finished run folders hold the same numbers, bit for bit."""
    pa, pb = load_state(a / "policy.pt"), load_state(b / "policy.pt")
    for part in ("encoder", "actor"):
        for name, tensor in pa[part].items():
            assert torch.equal(tensor, pb[part][name]), (part, name)
    assert (a / "log.csv").read_text() == (b / "log.csv").read_text()
    assert (a / "encoder.json").read_text().split('"data_s"')[0] == (
        (b / "encoder.json").read_text().split('"data_s"')[0]
    )


def _start_train(files: dict[str, Path], out: Path) -> subprocess.Popen:
    root = files["root"]
    cmd = [
        sys.executable,
        "-c",
        "from spinback.cli.main import app; app(prog_name='spinback')",
        "train",
        "--out",
        str(out),
        "--config",
        str(root / "tiny.json"),
        "--params",
        str(root / "params.json"),
    ]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _wait(proc: subprocess.Popen, ready: Callable[[], bool], limit: float = 40.0) -> None:
    start = time.monotonic()
    while not ready():
        assert proc.poll() is None, "the training ended before the moment to kill it"
        assert time.monotonic() - start < limit, "the moment to kill never came"
        time.sleep(0.02)


def _log_rows(path: Path) -> int:
    return len(path.read_text().splitlines()) - 1 if path.exists() else 0


def test_train_killed_at_several_moments_resumes_bit_for_bit(files, tmp_path) -> None:
    moments: dict[str, Callable[[Path], bool]] = {
        "settings written": lambda d: (d / "config.json").exists(),
        "encoder saved": lambda d: (d / "encoder.pt").exists(),
        "agent batches logged": lambda d: _log_rows(d / "log.csv") >= 2,
    }
    for k, (moment, ready) in enumerate(moments.items()):
        out = tmp_path / f"killed{k}"
        proc = _start_train(files, out)
        try:
            _wait(proc, lambda out=out, ready=ready: ready(out))
            if k == 0:  # meanwhile, a second process on the folder is refused by pid
                with pytest.raises(FolderInUseError, match=f"process {proc.pid}"):
                    train(CONFIG, out, params=PARAMS)
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        # What a kill inside an atomic write leaves behind: a half-written temporary.
        (out / ".policy.pt.killed.tmp").write_bytes(b"half a file")
        train(CONFIG, out, params=PARAMS)
        assert not (out / ".policy.pt.killed.tmp").exists(), moment
        assert not (out / "encoder_checkpoint.pt").exists(), moment
        _same_run(files["ref"], out)


def test_the_encoder_pretraining_resumes_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(64, 20, 3)).astype(np.float32)
    y = rng.normal(size=(64, 6))

    def fresh() -> TrajectoryEncoder:
        return build(lambda: TrajectoryEncoder(8, (8,)), torch.Generator().manual_seed(1))

    states: list[dict] = []
    settings = {"steps": 6, "head_steps": 4, "batch": 16, "lr": 1e-2}
    whole = fresh()
    losses = pretrain_encoder(
        whole,
        x,
        y,
        rng=np.random.default_rng(5),
        save=lambda s: states.append(load_round_trip(s)),  # a copy, as a file would be
        save_every_s=0.0,
        **settings,
    )
    assert [s["phase"] for s in states] == [0] * 6 + [1] * 4
    for state in (states[2], states[5], states[7]):  # inside each phase and at the switch
        resumed = fresh()
        again = pretrain_encoder(
            resumed, x, y, rng=np.random.default_rng(99), resume=state, **settings
        )
        assert again == losses
        for name, tensor in whole.state_dict().items():
            assert torch.equal(tensor, resumed.state_dict()[name]), name


def load_round_trip(state: dict) -> dict:
    """The state as the run folder keeps it (torch.save, read back weights-only)."""
    import io

    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def _evaluate(run: Path, *extra: str | Path):
    args = ["evaluate", "--policy", "drl", "--checkpoint", str(run), "--episodes", "30"]
    return CliRunner().invoke(app, args + [str(e) for e in extra])


def test_evaluate_flies_a_drl_run_in_its_own_world(files, tmp_path) -> None:
    ref, root = files["ref"], files["root"]
    own, explicit, table1 = (tmp_path / f"{n}.json" for n in ("own", "explicit", "table1"))
    assert _evaluate(ref, "--json", own).exit_code == 0
    assert _evaluate(ref, "--params", ref / "params.json", "--json", explicit).exit_code == 0
    assert _evaluate(ref, "--params", root / "table1.json", "--json", table1).exit_code == 0
    assert json.loads(own.read_text()) == json.loads(explicit.read_text())
    assert json.loads(own.read_text()) != json.loads(table1.read_text())


def _broken(files, tmp_path, change: Callable[[Path], None]) -> str:
    """The evaluate message for a copy of the reference run changed by ``change``."""
    run = tmp_path / "run"
    shutil.copytree(files["ref"], run)
    change(run)
    res = _evaluate(run)
    assert res.exit_code == 2 and "Traceback" not in res.output, res.output
    return " ".join(res.output.replace("│", " ").split())


def _rewrite_policy(run: Path, edit: Callable[[dict], None]) -> None:
    saved = load_state(run / "policy.pt")
    edit(saved)
    save_state(run / "policy.pt", saved)
    (run / manifest.MANIFEST).unlink()  # a folder from before manifests: checked on its own


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (lambda r: _rewrite_policy(r, lambda s: s.pop("meta")), "no meta string"),
        (lambda r: _rewrite_policy(r, lambda s: s.update(meta="[1")), "meta is not valid JSON"),
        (
            lambda r: _rewrite_policy(
                r, lambda s: s.update(meta=json.dumps({"y_hit": "x", "obs_dt": 1, "n_points": 2}))
            ),
            "meta y_hit must be a number",
        ),
        (
            lambda r: _rewrite_policy(
                r, lambda s: s["actor"].update({k: torch.zeros(2, 2) for k in s["actor"]})
            ),
            "its actor does not fit the run's config.json",
        ),
        (lambda r: (r / "policy.pt").write_bytes(b"not torch"), "policy.pt is not the file"),
        (lambda r: manifest.begin(r), "is incomplete"),
        (lambda r: (r / "params.json").write_text("[]"), "must be a JSON object"),
    ],
)
def test_a_malformed_run_folder_gets_a_message(files, tmp_path, change, fragment) -> None:
    assert fragment in _broken(files, tmp_path, change)


def test_a_malformed_checkpoint_is_refused_on_resume(files, tmp_path) -> None:
    run = tmp_path / "run"
    shutil.copytree(files["ref"], run)
    for name in ("policy.pt", "result.json", manifest.MANIFEST):
        (run / name).unlink()
    save_state(run / "checkpoint.pt", {"format": _CHECKPOINT_FORMAT, "agent": {"actor": {}}})
    with pytest.raises(ValueError, match="is not a checkpoint of this run"):
        train(CONFIG, run, params=PARAMS)


def test_a_checkpoint_of_an_older_format_is_refused_with_what_to_do(files, tmp_path) -> None:
    run = tmp_path / "run"
    shutil.copytree(files["ref"], run)
    for name in ("policy.pt", "result.json", manifest.MANIFEST):
        (run / name).unlink()
    save_state(run / "checkpoint.pt", {"format": 1, "agent": {"actor": {}}})
    with pytest.raises(ValueError, match=r"unknown format 1 .*remove it to restart"):
        train(CONFIG, run, params=PARAMS)


def test_an_interrupted_encoder_pretraining_resumes_from_its_checkpoint(files, tmp_path) -> None:
    out = tmp_path / "run"

    def stop(phase: str, done: int, total: int, info: dict) -> None:
        if phase == "encoder" and done >= 100:  # inside the head phase (steps 60-120)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(CONFIG, out, params=PARAMS, progress=stop)
    assert (out / "encoder_checkpoint.pt").exists() and not (out / "encoder.pt").exists()
    train(CONFIG, out, params=PARAMS)
    assert not (out / "encoder_checkpoint.pt").exists()
    _same_run(files["ref"], out)
