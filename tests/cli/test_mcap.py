"""``spinback predict`` on a ROS 2 MCAP file: the same prediction as from the CSV of the same
samples, and bad files as messages (no traceback)."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from spinback.cli.main import app
from tests.cli.test_predict import _csv
from tests.data.mcap_files import write_points


def test_predict_reads_mcap_like_csv(tmp_path) -> None:
    from spinback.data import read_csv

    csv_path, _, _ = _csv(tmp_path)
    tr = read_csv(csv_path)
    mcap_path = write_points(tmp_path / "ball.mcap", tr.t, tr.positions, topic="/tracker/ball")
    docs = []
    for path in (csv_path, mcap_path):
        out = tmp_path / f"{path.stem}-{path.suffix[1:]}.json"
        res = CliRunner().invoke(
            app, ["predict", "--trajectory", str(path), "--no-spin", "--json", str(out)]
        )
        assert res.exit_code == 0, res.output
        docs.append(json.loads(out.read_text()))
    assert "frame_id 'table' of /tracker/ball" in " ".join(res.output.split())
    # The MCAP clock starts at the first stamp and the CSV's at 0: the same times, to 1 ns.
    assert abs(docs[0]["bounce"]["t"] - docs[1]["bounce"]["t"]) < 1e-8
    for a, b in zip(docs[0]["hit"]["p"], docs[1]["hit"]["p"], strict=True):
        assert abs(a - b) < 1e-9


def test_bad_mcap_files_are_messages(tmp_path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    out = tmp_path / "p.json"
    env = {"COLUMNS": "300"}
    res = CliRunner().invoke(
        app, ["predict", "--trajectory", str(junk), "--json", str(out)], env=env
    )
    assert res.exit_code == 2 and "not a readable MCAP file" in res.output
    assert "Traceback" not in res.output
    two = write_points(
        tmp_path / "two.mcap", [0.0, 0.01], [[0, 0, 0.3], [0, 0.05, 0.3]], extra_topics=["/b"]
    )
    res = CliRunner().invoke(
        app, ["predict", "--trajectory", str(two), "--json", str(out)], env=env
    )
    assert res.exit_code == 2 and "choose one with --topic" in res.output
    res = CliRunner().invoke(
        app,
        ["predict", "--trajectory", str(two), "--topic", "/c", "--json", str(out)],
        env=env,
    )
    assert res.exit_code == 2 and "no topic '/c'" in res.output
