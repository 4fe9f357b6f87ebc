"""``mrgs dashboard`` as a user runs it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from mrgs.cli.main import main


def test_needs_a_source(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["dashboard"]) == 1
    assert "needs --team" in capsys.readouterr().err
    assert main(["dashboard", "--status", str(tmp_path / "nope")]) == 1
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["dashboard", "--status", str(tmp_path), "--catch-up"]) == 1
    assert "need --team" in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:  # a usage error, as every bad number
        main(["dashboard", "--status", str(tmp_path), "--port", "70000"])
    assert usage.value.code == 2 and "argument --port" in capsys.readouterr().err
    key = tmp_path / "key"
    key.write_text("  \n")
    assert main(["dashboard", "--team", "t", "--team-key-file", str(key)]) == 1
    assert "at least 16 bytes" in capsys.readouterr().err


def get_state(url: str, since: int | None = None) -> dict[str, Any]:
    q = "" if since is None else f"?since={since}&wait=10"
    with urllib.request.urlopen(f"{url}api/state{q}", timeout=20) as r:
        doc: dict[str, Any] = json.loads(r.read())
    return doc


def test_serves_status_folders_until_terminated(corridor: Any, tmp_path: Path) -> None:
    corridor.write_folders(tmp_path, corridor.step(1000.0))
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrgs", "dashboard", "--status", str(tmp_path), "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("mrgs dashboard: http://127.0.0.1:"), line
        url = line.split(": ", 1)[1].strip()
        snap = get_state(url)
        for _ in range(20):
            if len(snap["robots"]) == 3 and ["local", "r3"] in snap["views"]:
                break
            snap = get_state(url, since=snap["revision"])
        assert [r["id"] for r in snap["robots"]] == ["r1", "r2", "r3"]
        assert ["local", "r3"] in snap["views"]
        with urllib.request.urlopen(url + "api/map/local/r3.png", timeout=20) as r:
            assert r.read(8) == b"\x89PNG\r\n\x1a\n"
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_observes_a_team_over_zenoh(corridor: Any, tmp_path: Path) -> None:
    from mrgs.status import RobotStatus
    from mrgs.transport import TeamKeys, ZenohOptions, ZenohTransport
    from mrgs.wire import Endpoint, MapPublisher, StatusBody

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    key_file = tmp_path / "team.key"
    key_file.write_bytes(corridor.key)
    keys = TeamKeys(corridor.team)
    robot = ZenohTransport(ZenohOptions(listen=(endpoint,), multicast_scouting=False,
                                        gossip_scouting=False))
    token = robot.declare_token(keys.alive("r1"))
    ep = Endpoint("r1", corridor.key)
    publisher = MapPublisher(ep)
    grid = corridor.robots["r1"].maps[-1].grid.crop()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrgs", "dashboard", "--team", corridor.team, "--team-key-file",
         str(key_file), "--connect", endpoint, "--no-multicast", "--catch-up", "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().split(": ", 1)[1].strip()
        snap = get_state(url)
        sent = 0
        for k in range(200):
            rows = {r["id"]: r for r in snap["robots"]}
            if rows.get("r1", {}).get("bytes_sent", 0) > 0 and ["local", "r1"] in snap["views"]:
                break
            msgs = publisher.publish(grid, float(k)) if k % 10 == 0 else []
            for m in msgs:
                robot.publish(keys.map("r1"), m)
                sent += len(m)
            st = RobotStatus(robot="r1", team=corridor.team, time=1000.0 + k, bytes_sent=sent,
                             map_version=publisher.version)
            robot.publish(f"mrgs/{corridor.team}/r1/status",
                          ep.seal(publisher.version, st.time, StatusBody(st.to_json().encode())))
            snap = get_state(url, since=snap["revision"]) if k % 2 else get_state(url)
        rows = {r["id"]: r for r in snap["robots"]}
        assert rows["r1"]["liveness"] == "alive" and rows["r1"]["bytes_sent"] == sent
        token.close()
        robot.close()
        for _ in range(40):
            snap = get_state(url, since=snap["revision"])
            if snap["robots"][0]["liveness"] == "lost":
                break
        assert snap["robots"][0]["liveness"] == "lost"
    finally:
        robot.close()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
