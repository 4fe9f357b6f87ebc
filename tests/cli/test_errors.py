"""Every subcommand against missing, empty, truncated, corrupt and wrong-type inputs and
unwritable outputs: exit status 1, one line on stderr naming the file and the problem,
no traceback. Usage errors (bad numeric flags) are argparse's: exit status 2."""

from __future__ import annotations

import gzip
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from mrgs.cli.main import main
from mrgs.dashboard import DashboardState, StatusFolderSource
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.bag import StampedMap, write_rosbag2
from mrgs.io.mapfile import save_map
from mrgs.io.rosmsg import GRID_MSGTYPE, TF_MSGTYPE, grid_to_cdr, typestore

KEY = "0123456789abcdef0123456789abcdef"


def _grid(seed: int = 0, size: int = 40) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    data = rng.choice(np.array([-1, 0, 100], np.int8), size=(size, size))
    return OccupancyGrid(data, 0.1, Pose2(-1.0, -2.0, 0.0), "map", 1.0)


def _flaser(i: int) -> str:
    ranges = " ".join(f"{2.0 + 0.01 * ((i + k) % 7):.2f}" for k in range(180))
    return f"FLASER 180 {ranges} {0.05 * i:.3f} 0.0 0.0 0.0 0.0 0.0 {float(i)!r} host {i + 0.5!r}"


class Files:
    """Good and broken inputs in one temporary folder, made on demand."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.good_map = save_map(_grid(), root / "good.yaml")
        self.blocker = root / "blocker"          # a regular file: nothing can live under it
        self.blocker.write_text("not a folder\n")
        self.existing = root / "existing.txt"
        self.existing.write_text("I am a file\n")

    def unwritable(self, name: str) -> Path:
        """A path no one can create, root included: it lies under a regular file."""
        return self.blocker / name

    # --- map_server maps -------------------------------------------------------------
    def bad_map(self, kind: str) -> tuple[Path, Path]:
        """(the YAML to pass, the broken file the error must name)."""
        r = self.root
        text = (r / "good.yaml").read_text()
        pgm = (r / "good.pgm").read_bytes()
        if kind == "yaml-missing":
            return r / "missing.yaml", r / "missing.yaml"
        if kind.startswith("yaml-"):
            p = r / f"{kind}.yaml"
            if kind == "yaml-empty":
                p.write_text("")
            elif kind == "yaml-truncated":
                p.write_text(text[: len(text) // 3])
            elif kind == "yaml-corrupt":
                p.write_bytes(b"\xff\xfe\x00image: [unclosed\n\x00\x9c")
            elif kind == "yaml-wrong-type":
                p.write_text("- image\n- good.pgm\n")
            elif kind == "yaml-dir":
                p.mkdir()
            elif kind == "yaml-bad-field":
                p.write_text(text.replace("resolution: 0.1", "resolution: [0.1]"))
            return p, p
        img = r / f"{kind}.pgm"
        if kind == "pgm-missing":
            pass
        elif kind == "pgm-empty":
            img.write_bytes(b"")
        elif kind == "pgm-truncated":
            img.write_bytes(pgm[: len(pgm) // 2])
        elif kind == "pgm-corrupt":
            img.write_bytes(b"P5\n40 4x\n255\n" + pgm[20:])
        elif kind == "pgm-20-digits":
            img.write_bytes(b"P2\n2 1\n255\n0 " + b"9" * 20 + b"\n")
        elif kind == "pgm-dir":
            img.mkdir()
        y = r / f"{kind}.yaml"
        y.write_text(text.replace("image: good.pgm", f"image: {img.name}"))
        return y, img

    # --- bags --------------------------------------------------------------------
    def good_bag(self, name: str = "good_bag") -> Path:
        p = self.root / name
        if not p.exists():
            maps = [StampedMap(1.0 + i, _grid(i, 60), Pose2(0.1 * i, 0.0, 0.0), i)
                    for i in range(30)]
            write_rosbag2(p, maps, storage="mcap")
        return p

    def bad_bag(self, kind: str) -> Path:
        r = self.root
        p = r / f"bag-{kind}"
        if kind == "missing":
            return p
        if kind == "empty":
            p = r / "empty.bag"
            p.write_bytes(b"")
            return p
        if kind == "wrong-type":
            p.mkdir()
            (p / "notes.txt").write_text("no bag here\n")
            return p
        if kind == "bad-tf":
            st = typestore("ros2")
            with Writer(p, version=9, storage_plugin=StoragePlugin.MCAP) as w:
                m = w.add_connection("/map", GRID_MSGTYPE, typestore=st)
                t = w.add_connection("/tf", TF_MSGTYPE, typestore=st)
                w.write(t, 1, b"\x00\x01\x00\x00\xff\xff\xff\x7f")
                w.write(m, 2, grid_to_cdr(_grid(), "map", 1.0))
            return p
        good = self.good_bag()
        mcap = next(good.glob("*.mcap"))
        data = bytearray(mcap.read_bytes())
        p.mkdir()
        (p / "metadata.yaml").write_bytes((good / "metadata.yaml").read_bytes())
        if kind == "truncated":
            data = data[: len(data) // 2]
        elif kind == "corrupt":  # header and index intact: opening works, reading fails
            for off in range(len(data) // 4, 3 * len(data) // 4, 97):
                data[off] ^= 0xFF
        (p / mcap.name).write_bytes(bytes(data))
        return p

    # --- CARMEN logs -------------------------------------------------------------
    def bad_log(self, kind: str) -> Path:
        r = self.root
        good = "\n".join(_flaser(i) for i in range(40)) + "\n"
        if kind == "missing":
            return r / "missing.log"
        if kind == "empty":
            p = r / "empty.log"
            p.write_text("")
        elif kind == "truncated":
            p = r / "truncated.log.gz"
            blob = gzip.compress(good.encode())
            p.write_bytes(blob[: len(blob) // 2])
        elif kind == "corrupt":
            p = r / "corrupt.log.gz"
            p.write_bytes(b"\x1f\x8b\x08\x00" + os.urandom(300))
        elif kind == "corrupt-line":
            p = r / "corrupt-line.log"
            p.write_text(good + "FLASER 180 1.0 2.0\n")
        else:  # wrong-type: a folder where the log should be
            p = r / "folder.log"
            p.mkdir()
        return p

    # --- config files and keys ---------------------------------------------------
    def bad_config(self, kind: str) -> Path:
        p = self.root / f"config-{kind}.yaml"
        if kind == "missing":
            return p
        if kind == "dir":
            p.mkdir()
            return p
        content = {
            "corrupt": "speed: [1, 2\n  team: {",
            "binary": "\x00\x01\x02 \xff",
            "wrong-type": "- speed\n- 2\n",
            "unknown-key": "sped: 2\n",
            "bad-value": "speed: fast\n",
            "bad-range": "port: 70000\n",
            "list-for-scalar": "speed: [1, 2]\n",
        }[kind]
        p.write_text(content)
        return p

    def bad_key(self, kind: str) -> Path:
        p = self.root / f"key-{kind}"
        if kind == "empty":
            p.write_text("")
        elif kind == "dir":
            p.mkdir()
        return p


@dataclass(frozen=True)
class Case:
    """One failing command line: ``build(files) -> (argv, names)``; every name must
    appear in the error line."""

    id: str
    build: Callable[[Files], tuple[list[str], list[str]]]


MAP_KINDS = ("yaml-missing", "yaml-empty", "yaml-truncated", "yaml-corrupt", "yaml-wrong-type",
             "yaml-dir", "yaml-bad-field", "pgm-missing", "pgm-empty", "pgm-truncated",
             "pgm-corrupt", "pgm-20-digits", "pgm-dir")
BAG_KINDS = ("missing", "empty", "truncated", "corrupt", "bad-tf", "wrong-type")
LOG_KINDS = ("missing", "empty", "truncated", "corrupt", "corrupt-line", "wrong-type")
CONFIG_KINDS = ("missing", "corrupt", "binary", "wrong-type", "dir", "unknown-key",
                "bad-value", "bad-range", "list-for-scalar")


def _map_cases() -> list[Case]:
    out = []
    for kind in MAP_KINDS:
        def show(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            y, bad = f.bad_map(k)
            return ["show", str(y), "-o", str(f.root / "o.png")], [str(bad)]

        def align(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            y, bad = f.bad_map(k)
            return ["align", str(f.good_map), str(y)], [str(bad)]

        def fuse(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            y, bad = f.bad_map(k)
            return ["fuse", str(y), str(f.good_map), "-o", str(f.root / "f.yaml")], [str(bad)]

        def merge(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            y, bad = f.bad_map(k)
            return ["merge", str(f.good_map), str(y), "--out", str(f.root / "m")], [str(bad)]

        out += [Case(f"show-{kind}", show), Case(f"align-{kind}", align),
                Case(f"fuse-{kind}", fuse), Case(f"merge-{kind}", merge)]
    return out


def _bag_cases() -> list[Case]:
    out = []
    for kind in BAG_KINDS:
        def convert(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            b = f.bad_bag(k)
            return ["convert", str(b), "--out", str(f.root / "c")], [str(b)]

        def robot(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            b = f.bad_bag(k)
            return ["robot", "--source", str(b), "--out", str(f.root / "r"),
                    "--no-multicast", "--duration", "0.1"], [str(b)]

        out += [Case(f"convert-{kind}", convert), Case(f"robot-source-{kind}", robot)]
    return out


def _log_cases() -> list[Case]:
    out = []
    for kind in LOG_KINDS:
        def mapper(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            log = f.bad_log(k)
            return ["map", str(log), "--out", str(f.root / "mp"), "--no-progress"], [str(log)]

        out.append(Case(f"map-{kind}", mapper))
    return out


def _config_cases() -> list[Case]:
    out = []
    for kind in CONFIG_KINDS:
        for cmd in ("robot", "mission"):
            def config(f: Files, k: str = kind, c: str = cmd) -> tuple[list[str], list[str]]:
                p = f.bad_config(k)
                names = [str(p)] + (["sped", "speed"] if k == "unknown-key" else [])
                return [c, "--config", str(p)], names

            out.append(Case(f"{cmd}-config-{kind}", config))
    return out


def _key_cases() -> list[Case]:
    out = []
    for kind in ("missing", "empty", "dir"):
        def robot(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            key = f.bad_key(k)
            return ["robot", "--team-key-file", str(key), "--source", str(f.good_bag()),
                    "--duration", "0.1"], [str(key)]

        def dashboard(f: Files, k: str = kind) -> tuple[list[str], list[str]]:
            key = f.bad_key(k)
            return ["dashboard", "--team", "t", "--team-key-file", str(key)], [str(key)]

        out += [Case(f"robot-key-{kind}", robot), Case(f"dashboard-key-{kind}", dashboard)]
    return out


def _compression_data(f: Files, broken: str | None = None) -> Path:
    """A data folder of small grids for ``bench compression`` (one broken if asked)."""
    from mrgs.bench.compression import DATASETS
    from mrgs.io.pgm import write_pgm

    d = f.root / ("cdata" if broken is None else "cdata-broken")
    d.mkdir(exist_ok=True)
    for i, name in enumerate(DATASETS.values()):
        pixels = np.where(_grid(i, 64).data == 100, 0, 254).astype(np.uint8)
        write_pgm(d / name, pixels)
    if broken is not None:
        (d / DATASETS["intel"]).write_bytes(broken.encode())
    return d


def _out(argv: Callable[[Files, Path], list[str]], name: str) -> Callable[
        [Files], tuple[list[str], list[str]]]:
    def build(f: Files) -> tuple[list[str], list[str]]:
        p = f.unwritable(name)
        return argv(f, p), [str(p)]
    return build


def _existing(argv: Callable[[Files, Path], list[str]]) -> Callable[
        [Files], tuple[list[str], list[str]]]:
    def build(f: Files) -> tuple[list[str], list[str]]:
        return argv(f, f.existing), [str(f.existing)]
    return build


def _output_cases() -> list[Case]:
    def show(f: Files, p: Path) -> list[str]:
        return ["show", str(f.good_map), "-o", str(p)]

    return [
        Case("show-o-unwritable", _out(show, "map.png")),
        Case("show-o-proc", lambda f: (["show", str(f.good_map), "-o", "/proc/mrgs/x.png"],
                                       ["/proc/mrgs/x.png"])),
        Case("fuse-o-unwritable", _out(lambda f, p: [
            "fuse", str(f.good_map), str(f.good_map), "-o", str(p), "--transform", "0,0,0"],
            "f.yaml")),
        Case("map-out-unwritable", _out(lambda f, p: [
            "map", str(f.bad_log("corrupt-line").with_name("ok.log")), "--out", str(p)], "d")),
        Case("map-png-unwritable", _out(lambda f, p: [
            "map", str(_ok_log(f)), "--out", str(f.root / "mp"), "--png", str(p)], "m.png")),
        Case("convert-out-unwritable", _out(lambda f, p: [
            "convert", str(f.good_bag()), "--out", str(p)], "c")),
        Case("convert-out-existing-file", _existing(lambda f, p: [
            "convert", str(f.good_bag()), "--out", str(p)])),
        Case("merge-out-unwritable", _out(lambda f, p: [
            "merge", str(f.good_map), "--out", str(p)], "m")),
        Case("merge-out-existing-file", _existing(lambda f, p: [
            "merge", str(f.good_map), "--out", str(p)])),
        Case("merge-json-unwritable", _out(lambda f, p: [
            "merge", str(f.good_map), "--out", str(f.root / "m"), "--json", str(p)], "m.json")),
        Case("robot-out-unwritable", _out(lambda f, p: [
            "robot", "--source", str(f.good_bag()), "--out", str(p), "--duration", "0.1"], "r")),
        Case("robot-out-existing-file", _existing(lambda f, p: [
            "robot", "--source", str(f.good_bag()), "--out", str(p), "--duration", "0.1"])),
        Case("mission-out-unwritable", _out(lambda f, p: ["mission", "--out", str(p)], "ms")),
        Case("mission-out-existing-file", _existing(lambda f, p: [
            "mission", "--out", str(p)])),
        Case("mission-json-unwritable", _out(lambda f, p: [
            "mission", "--out", str(f.root / "ms"), "--json", str(p)], "r.json")),
        Case("bench-compression-json-unwritable", _out(lambda f, p: [
            "bench", "compression", "--data", str(_compression_data(f)), "--runs", "1",
            "--codec", "lz4", "--json", str(p)], "c.json")),
        Case("bench-compression-plot-unwritable", _out(lambda f, p: [
            "bench", "compression", "--data", str(_compression_data(f)), "--runs", "1",
            "--codec", "lz4", "--plot", str(p)], "c.png")),
        Case("bench-compression-data-corrupt", lambda f: (
            ["bench", "compression", "--data", str(_compression_data(f, "P5\n1 x\n")),
             "--runs", "1", "--codec", "lz4"],
            [str(f.root / "cdata-broken" / "intel.pgm")])),
        Case("bench-fusion-json-unwritable", _out(lambda f, p: [
            "bench", "fusion", "--pairs", "1", "--json", str(p)], "f.json")),
        Case("bench-stream-json-unwritable", _out(lambda f, p: [
            "bench", "stream", str(f.good_bag()), "--repeat", "1", "--json", str(p)], "s.json")),
        Case("bench-transport-json-unwritable", _out(lambda f, p: [
            "bench", "transport", "--messages", "1", "--json", str(p)], "t.json")),
        Case("dashboard-status-missing", lambda f: (
            ["dashboard", "--status", str(f.root / "nothing")], [str(f.root / "nothing")])),
        Case("mission-dataset-missing", lambda f: (
            ["mission", "--dataset", str(f.root / "nothing.log"), "--out", str(f.root / "ms")],
            [str(f.root / "nothing.log")])),
        Case("mission-dataset-too-few-bags", lambda f: (
            ["mission", "--dataset", str(_one_bag_dir(f)), "--robots", "2", "--out",
             str(f.root / "ms")], [str(f.root / "one-bag")])),
        Case("mission-dataset-empty-folder", lambda f: (
            ["mission", "--dataset", str(_empty_dir(f)), "--out", str(f.root / "ms")],
            [str(f.root / "no-bags")])),
    ]


def _ok_log(f: Files) -> Path:
    p = f.root / "ok.log"
    p.write_text("\n".join(_flaser(i) for i in range(40)) + "\n")
    return p


def _one_bag_dir(f: Files) -> Path:
    p = f.root / "one-bag"
    p.mkdir(exist_ok=True)
    (p / "a.bag").write_bytes(b"")
    return p


def _empty_dir(f: Files) -> Path:
    p = f.root / "no-bags"
    p.mkdir(exist_ok=True)
    return p


CASES = (_map_cases() + _bag_cases() + _log_cases() + _config_cases() + _key_cases()
         + _output_cases())


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_every_failure_is_one_line(case: Case, tmp_path: Path,
                                   monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("MRGS_TEAM_KEY", KEY)
    files = Files(tmp_path)
    if case.id == "map-out-unwritable":
        _ok_log(files)
    argv, names = case.build(files)
    capsys.readouterr()
    code = main(argv)  # any exception escaping main() fails the test
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 1, err
    assert "Traceback" not in err
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith(f"mrgs {argv[0]}: error: "), line
    for name in names:
        assert name in line, line


def test_console_script_prints_no_traceback(tmp_path: Path) -> None:
    """The same boundary through a real ``python -m mrgs`` process."""
    import subprocess
    import sys

    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    grid = save_map(_grid(), tmp_path / "g.yaml")
    argv = [sys.executable, "-m", "mrgs", "show", str(grid), "-o", str(blocker / "x.png")]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert str(blocker / "x.png") in proc.stderr


# --- usage errors: argparse rejects bad numbers before anything runs (exit status 2) ---

USAGE = [
    (["mission", "--robots", "-1"], "--robots"),
    (["mission", "--robots", "0"], "--robots"),
    (["mission", "--port", "70000"], "--port"),
    (["mission", "--speed", "-1"], "--speed"),
    (["mission", "--timeout", "0"], "--timeout"),
    (["mission", "--every", "0"], "--every"),
    (["robot", "--port", "70000"], "--port"),
    (["robot", "--port", "-1"], "--port"),
    (["robot", "--lease", "0"], "--lease"),
    (["robot", "--every", "0"], "--every"),
    (["robot", "--speed", "nan"], "--speed"),
    (["robot", "--dam-interval", "-1"], "--dam-interval"),
    (["robot", "--footprint-radius", "-0.1"], "--footprint-radius"),
    (["robot", "--dam-min-change", "-5"], "--dam-min-change"),
    (["robot", "--duration", "0"], "--duration"),
    (["robot", "--ros2-domain", "300"], "--ros2-domain"),
    (["dashboard", "--status", ".", "--port", "70000"], "--port"),
    (["dashboard", "--status", ".", "--lost-after", "0"], "--lost-after"),
    (["show", "x.yaml", "-o", "x.png", "--scale", "0"], "--scale"),
    (["map", "x.log", "--out", "o", "--resolution", "0"], "--resolution"),
    (["map", "x.log", "--out", "o", "--every", "-1"], "--every"),
]


@pytest.mark.parametrize(("argv", "flag"), USAGE, ids=[" ".join(a) for a, _ in USAGE])
def test_bad_numbers_are_usage_errors(argv: list[str], flag: str, tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # were the number accepted, nothing lands in the checkout
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {flag}" in err and "Traceback" not in err


def test_mission_on_a_log_rejects_negative_robots(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """``--robots -1`` on a CARMEN log planned no robot at all and exited 0."""
    log = tmp_path / "a.log"
    log.write_text(_flaser(0) + "\n")
    with pytest.raises(SystemExit) as info:
        main(["mission", "--dataset", str(log), "--robots", "-1", "--out", str(tmp_path / "m")])
    assert info.value.code == 2


@pytest.mark.parametrize("robots", [0, -1])
def test_mission_plan_rejects_fewer_than_one_robot(tmp_path: Path, robots: int) -> None:
    from mrgs.errors import ConfigError
    from mrgs.node.mission import MissionConfig, plan_mission

    log = tmp_path / "a.log"
    log.write_text(_flaser(0) + "\n")
    with pytest.raises(ConfigError, match="at least one robot"):
        plan_mission(MissionConfig(dataset=str(log), robots=robots))


# --- outputs into folders that do not exist yet are created ---------------------------

def test_bench_compression_creates_output_folders(tmp_path: Path) -> None:
    f = Files(tmp_path)
    js, png = tmp_path / "new" / "deep" / "c.json", tmp_path / "new2" / "c.png"
    assert main(["bench", "compression", "--data", str(_compression_data(f)), "--runs", "1",
                 "--codec", "lz4", "--killian", "none", "--json", str(js),
                 "--plot", str(png)]) == 0
    assert "datasets" in json.loads(js.read_text())
    assert png.stat().st_size > 0


def test_bench_stream_creates_output_folder(tmp_path: Path) -> None:
    f = Files(tmp_path)
    js = tmp_path / "new" / "s.json"
    assert main(["bench", "stream", str(f.good_bag()), "--repeat", "1", "--json", str(js)]) == 0
    assert "bags" in json.loads(js.read_text())


def test_bench_fusion_and_transport_create_output_folders_first(tmp_path: Path) -> None:
    """Both check and create their output folder before they run (and fail here on bad
    arguments, after the folder exists)."""
    a, b = tmp_path / "f" / "f.json", tmp_path / "t" / "t.json"
    assert main(["bench", "fusion", "--pairs", "1", "--methods", "nope", "--json", str(a)]) == 1
    assert main(["bench", "transport", "--sizes", "x", "--json", str(b)]) == 1
    assert a.parent.is_dir() and b.parent.is_dir()


# --- the dashboard's status folder thread ---------------------------------------------

WRONG_TYPES = [
    {"robot": "r1", "peers": {"a": {"last_seen": "yesterday"}}},
    {"robot": "r1", "complete": {"path": 5}},
    {"robot": "r1", "history": [{"t": "now"}]},
    {"robot": "r1", "time": "noon"},
    {"robot": "r1", "bytes_sent": "many"},
    {"robot": 5},
    {"robot": "r1", "rejected": {"bad": "x"}},
    {"robot": "r1", "complete": {"transforms": {"a": "b"}, "version": "v"}},
    {"robot": "r1", "pose": {"x": "a"}},
]


@pytest.mark.parametrize("doc", WRONG_TYPES, ids=[json.dumps(d) for d in WRONG_TYPES])
def test_status_with_wrong_types_is_an_error_not_a_dead_thread(tmp_path: Path,
                                                               doc: dict[str, object]) -> None:
    folder = tmp_path / "r1"
    folder.mkdir()
    status = folder / "status.json"
    status.write_text(json.dumps(doc))
    state = DashboardState("t")
    source = StatusFolderSource([folder], state)
    assert source.poll() == 0
    assert str(status) in source.errors[status]
    assert state.status("r1") is None
    state.snapshot()  # what the page shows still renders
    # the source keeps working once the robot writes a good status
    status.write_text(json.dumps({"robot": "r1", "time": 1.0}))
    os.utime(status, ns=(1, 1))
    assert source.poll() == 1
    assert state.status("r1") is not None and status not in source.errors


def test_dashboard_loads_complete_map_of_a_relative_out(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A robot run with a relative ``--out`` writes a path relative to its working folder;
    the dashboard must not resolve it again against the status folder."""
    monkeypatch.chdir(tmp_path)
    out = Path("mission") / "r1"
    out.mkdir(parents=True)
    path = save_map(_grid(), out / "complete.yaml")
    assert not path.is_absolute()
    (out / "status.json").write_text(json.dumps(
        {"robot": "r1", "complete": {"path": str(path), "version": 3, "placed": ["r1"]}}))
    state = DashboardState("t")
    StatusFolderSource([Path("mission")], state).poll()
    view = state.map_view(("complete", "r1"))
    assert view is not None and view.grid.equals(_grid())
