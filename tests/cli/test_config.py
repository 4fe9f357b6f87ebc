"""``--config FILE.yaml`` and ``--print-config`` of ``mrgs robot`` and ``mrgs mission``."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from mrgs.cli.config import ConfiguredCommand
from mrgs.cli.main import build_parser, main
from mrgs.errors import ConfigError

ROBOT = ["robot", "--robot-id", "r1", "--team", "lab", "--team-key-file", "team.key",
         "--mode", "mapper", "--source", "runs/r1.bag", "--topic", "/robot_1/map",
         "--every", "10", "--run", "0/3", "--speed", "2.5", "--out", "out/r1",
         "--listen", "tcp/127.0.0.1:7001", "--connect", "tcp/127.0.0.1:7002",
         "--connect", "tcp/127.0.0.1:7003", "--no-multicast", "--lease", "1.5",
         "--zenoh-config", 'gateway={"south": [1, 2]}', "--reference", "r2",
         "--method", "hough", "--dam-interval", "0.25", "--dam-min-change", "3",
         "--duration", "90", "--dashboard", "--port", "0", "--tf", "none",
         "--ros2-connect", "tcp/localhost:7447", "--ros2-publish", "--ros2-domain", "7",
         "--stream-tile", "64", "--stream-codec", "zstd-3", "--stream-codec", "lz4",
         "--stream-keyframe-codec", "zstd-19", "--stream-large-cells", "1000",
         "--stream-keyframe-every", "5", "--stream-keyframe-interval", "12.5",
         "--stream-digest-interval", "0", "--footprint-radius", "0.25"]
MISSION = ["mission", "--dataset", "logs/intel.clf", "--robots", "4", "--mode", "mixed",
           "--speed", "0", "--out", "runs/m1", "--json", "runs/m1.json", "--timeout", "300",
           "--every", "40", "--method", "features", "--dashboard", "--port", "9000",
           "--linger", "2", "--dam-interval", "1", "--dam-min-change", "0",
           "--stream-codec", "mrgs-cm", "--stream-tile", "16", "--footprint-radius", "0"]


def resolved(argv: list[str]) -> argparse.Namespace:
    """What the command would run with: flags and config file resolved."""
    args = build_parser().parse_args(argv)
    command = args.func
    assert isinstance(command, ConfiguredCommand)
    return command.resolve(args)


def options(ns: argparse.Namespace) -> dict[str, Any]:
    return {k: v for k, v in vars(ns).items()
            if k not in ("config", "print_config", "func", "verbose", "command")}


@pytest.mark.parametrize("argv", [ROBOT, MISSION, ["robot"], ["mission"]],
                         ids=["robot", "mission", "robot-defaults", "mission-defaults"])
def test_printed_config_reproduces_the_run(argv: list[str], tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    want = resolved(argv)
    assert main([*argv, "--print-config"]) == 0
    printed = capsys.readouterr().out
    cfg = tmp_path / "run.yaml"
    cfg.write_text(printed)
    got = resolved([argv[0], "--config", str(cfg)])
    assert options(got) == options(want)
    # every option of the command is in the file, under its flag name
    keys = set(yaml.safe_load(printed))
    assert "robot-id" in keys or "dataset" in keys
    assert len(keys) == len(options(want))


def test_flags_override_the_file(tmp_path: Path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("team: lab\nspeed: 3\nconnect: [tcp/a:1, tcp/b:2]\nno_multicast: true\n"
                   "stream-codec: zstd-3\nout: runs/r1\n")
    ns = resolved(["robot", "--config", str(cfg), "--speed", "1.0",
                   "--connect", "tcp/c:3"])
    assert ns.team == "lab" and ns.no_multicast is True and ns.out == Path("runs/r1")
    assert ns.speed == 1.0                  # a flag equal to the default still wins
    assert ns.connect == ["tcp/c:3"]        # a repeatable flag replaces the file's list
    assert ns.stream_codec == ["zstd-3"]    # one value for a repeatable option is a list
    assert isinstance(ns.speed, float)
    flags_first = resolved(["robot", "--speed", "1.0", "--config", str(cfg)])
    assert flags_first.speed == 1.0


def test_empty_file_and_nulls_mean_defaults(tmp_path: Path) -> None:
    empty, nulls = tmp_path / "empty.yaml", tmp_path / "nulls.yaml"
    empty.write_text("")
    nulls.write_text("speed: null\njson: null\n")
    defaults = options(resolved(["mission"]))
    assert options(resolved(["mission", "--config", str(empty)])) == defaults
    assert options(resolved(["mission", "--config", str(nulls)])) == defaults


@pytest.mark.parametrize(("text", "message"), [
    ("sped: 2\n", r"unknown option 'sped'; did you mean 'speed'\?"),
    ("dam-intervall: 2\n", r"unknown option 'dam-intervall'; did you mean 'dam-interval'\?"),
    ("zzz: 1\n", r"unknown option 'zzz'$"),
    ("config: other.yaml\n", r"unknown option 'config'"),
    ("speed: fast\n", r"speed: must be a number >= 0, got 'fast'"),
    ("port: 70000\n", r"port: must be an integer within 0..65535, got '70000'"),
    ("mode: solo\n", r"mode: 'solo' is not one of distributed, mapper, central"),
    ("no-multicast: 1\n", r"no-multicast: expected true or false, got 1"),
    ("speed: [1, 2]\n", r"speed: expected one value"),
    ("team: true\n", r"team: expected one value, got True"),
    ("every: 2.5\n", r"every: must be an integer >= 1, got '2.5'"),
    ("- speed\n", r"expected a mapping of option: value, got a list"),
    ("speed: [1\n", r"not valid YAML \(line 2\)"),
])
def test_bad_files_name_the_file_and_key(text: str, message: str, tmp_path: Path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        resolved(["robot", "--config", str(cfg)])
    assert str(info.value).startswith(f"--config {cfg}: ")


def test_mission_passes_dam_and_stream_options_to_its_robots(tmp_path: Path) -> None:
    from mrgs.cli.node_options import robot_passthrough
    from mrgs.node.mission import MissionConfig, RobotPlan, robot_argv

    ns = resolved(MISSION)
    cfg = MissionConfig(out=tmp_path, robot_args=robot_passthrough(ns))
    argv = robot_argv(RobotPlan("robot1", "distributed", "a.bag"), cfg, "team",
                      tmp_path / "k", 7000, [])
    robot = resolved(argv[argv.index("robot"):])
    for dest in ("dam_interval", "dam_min_change", "stream_codec", "stream_tile",
                 "stream_keyframe_codec", "stream_large_cells", "stream_keyframe_every",
                 "stream_keyframe_interval", "stream_digest_interval", "stream_large_codec",
                 "footprint_radius"):
        assert getattr(robot, dest) == getattr(ns, dest), dest
    assert robot.dam_interval == 1.0 and robot.stream_codec == ["mrgs-cm"]
    assert robot.footprint_radius == 0.0     # the filter turned off for the whole team
    # a mission without them starts its robots exactly as before
    plain = robot_argv(RobotPlan("robot1", "distributed", "a.bag"),
                       MissionConfig(out=tmp_path, robot_args=robot_passthrough(
                           resolved(["mission"]))), "team", tmp_path / "k", 7000, [])
    assert not any(a.startswith(("--dam-", "--stream-", "--footprint-", "--skip-"))
                   for a in plain)
    cut = robot_argv(RobotPlan("robot1", "distributed", "a.bag"),
                     MissionConfig(out=tmp_path, robot_args=robot_passthrough(
                         resolved(["mission", "--skip-empty", "5"]))), "team", tmp_path / "k",
                     7000, [])
    assert resolved(cut[cut.index("robot"):]).skip_empty == 5.0
    from mrgs.cli.node_options import SKIP_EMPTY
    from mrgs.node.config import NodeConfig

    assert resolved(["robot"]).skip_empty == SKIP_EMPTY == NodeConfig("r", "t", b"k").skip_empty


def test_robot_builds_its_stream_config_from_the_options() -> None:
    from mrgs.cli.node_options import dam_policy, stream_config

    ns = resolved(ROBOT)
    stream, dam = stream_config(ns), dam_policy(ns)
    assert stream.tile == 64 and stream.codecs == ("zstd-3", "lz4")
    assert stream.keyframe_codecs == ("zstd-19",) and stream.large_cells == 1000
    assert stream.keyframe_every == 5 and stream.keyframe_interval == 12.5
    assert stream.digest_interval == 0.0
    assert dam.min_interval == 0.25 and dam.min_changed_cells == 3


def test_unknown_codec_is_a_one_line_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("MRGS_TEAM_KEY", "0123456789abcdef0123")
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("stream-codec: [nope]\nsource: missing.bag\n")
    assert main(["robot", "--config", str(cfg)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "codec 'nope' unknown" in err[0]


def test_readme_example_is_a_valid_robot_config(tmp_path: Path) -> None:
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    block = readme.split("```yaml\n# robot.yaml\n", 1)[1].split("```", 1)[0]
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(block)
    ns = resolved(["robot", "--config", str(cfg)])
    assert ns.connect == ["tcp/192.0.2.2:7447", "tcp/192.0.2.3:7447"] and ns.no_multicast
    assert ns.dam_interval == 2.0 and ns.stream_codec == ["mrgs-cm"] and ns.out == Path("r1/")


_TEXT = st.text(st.characters(blacklist_categories=("Cs", "Cc")), min_size=1, max_size=12
                ).filter(lambda s: not s.startswith("-") and s.strip() == s and s != "")


@settings(max_examples=40, deadline=None)
@given(team=_TEXT, topic=_TEXT, connect=st.lists(_TEXT, max_size=3),
       speed=st.floats(0, 1e6, allow_nan=False), every=st.integers(1, 10**9),
       lease=st.floats(1e-3, 1e3), port=st.integers(0, 65535),
       keyframe_interval=st.floats(0, 1e4), multicast=st.booleans())
def test_any_flags_round_trip_through_the_printed_file(
        team: str, topic: str, connect: list[str], speed: float, every: int, lease: float,
        port: int, keyframe_interval: float, multicast: bool) -> None:
    import tempfile

    argv = ["robot", "--team", team, "--topic", topic, "--speed", repr(speed),
            "--every", str(every), "--lease", repr(lease), "--port", str(port),
            "--stream-keyframe-interval", repr(keyframe_interval)]
    for c in connect:
        argv += ["--connect", c]
    if not multicast:
        argv.append("--no-multicast")
    want = resolved(argv)
    command = want.func
    assert isinstance(command, ConfiguredCommand)
    with tempfile.TemporaryDirectory() as d:
        cfg = Path(d) / "robot.yaml"
        cfg.write_text(command.dump(want))
        assert options(resolved(["robot", "--config", str(cfg)])) == options(want)


def test_default_options_are_the_library_defaults() -> None:
    from mrgs.cli.node_options import dam_policy, stream_config
    from mrgs.dam import DamPolicy
    from mrgs.wire.publisher import StreamConfig

    ns = resolved(["robot"])
    assert stream_config(ns) == StreamConfig() and dam_policy(ns) == DamPolicy()
