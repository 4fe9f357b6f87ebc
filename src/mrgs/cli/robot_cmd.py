"""``mrgs robot``: one robot of the team as one process."""

from __future__ import annotations

import argparse
import json
import logging
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mrgs.cli.args import number, output_dir, port
from mrgs.cli.config import enable_config
from mrgs.cli.node_options import add_dam_stream_options, dam_policy, stream_config
from mrgs.errors import ConfigError

if TYPE_CHECKING:
    from mrgs.geometry import Pose2
    from mrgs.node.launch import StopSignals

__all__ = ["read_team_key", "register", "run"]

log = logging.getLogger(__name__)


def register(sub: Any) -> None:
    """Add ``mrgs robot``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "robot", help="run one robot: share its map, fuse the team's",
        description=("One robot as one process: replays a SLAM source through the map dam, "
                     "publishes signed map updates over Zenoh, receives the teammates' maps "
                     "and keeps writing its complete map and status.json to --out."),
    )
    p.add_argument("--robot-id", help="stable robot id (default: from the primary MAC)")
    p.add_argument("--team", default="default", help="team name (default: default)")
    p.add_argument("--team-key-file", type=Path,
                   help="file holding the team key (or set MRGS_TEAM_KEY)")
    p.add_argument("--mode", choices=("distributed", "mapper", "central"),
                   default="distributed")
    p.add_argument("--source", help="bag, CARMEN log (log:PATH) or ros2:/topic")
    p.add_argument("--topic", default="/map", help="map topic in a bag (default: /map)")
    p.add_argument("--every", type=number(int, 1), default=25,
                   help="CARMEN sources: a map every K scans (default: 25)")
    p.add_argument("--run", help="CARMEN sources: robot run I/N of the log (e.g. 0/3)")
    p.add_argument("--speed", type=number(float, 0), default=1.0,
                   help="replay speed factor; 0 = as fast as possible (default: 1)")
    p.add_argument("--out", type=Path, help="folder for complete map + status.json")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to: a teammate, or the site's router "
                        "(mrgs router; repeatable)")
    p.add_argument("--no-multicast", action="store_true", help="disable multicast scouting")
    p.add_argument("--lease", type=number(float, 0, above=True), default=3.0,
                   help="seconds of silence before a teammate is declared lost (default: 3)")
    p.add_argument("--zenoh-config", action="append", default=[], metavar="PATH=JSON",
                   help="extra Zenoh config entry, e.g. 'gateway={\"south\": [...]}' to "
                        "relay between two links (a chain A-B-C; repeatable)")
    p.add_argument("--reference", help="robot whose frame is the complete map's")
    p.add_argument("--method", default="auto", help="alignment method (default: auto)")
    p.add_argument("--pose-rate", type=number(float, 0), default=2.0,
                   help="most pose messages per second (default: 2; 0 = none)")
    p.add_argument("--pose-heartbeat", type=number(float, 0, above=True), default=5.0,
                   help="send the pose at least every this many seconds (default: 5)")
    p.add_argument("--duration", type=number(float, 0, above=True),
                   help="stop after this many seconds")
    p.add_argument("--dashboard", action="store_true",
                   help="serve the live dashboard of what this robot hears")
    p.add_argument("--port", type=port, default=8765,
                   help="dashboard port on 127.0.0.1 (default: 8765; 0 = any free port)")
    ros = p.add_argument_group("ROS 2 (rmw_zenoh; see docs/ros2.md)")
    ros.add_argument("--tf", default="ros2:/tf",
                     help="ros2 sources: the transforms topic, or 'none' (default: ros2:/tf)")
    ros.add_argument("--ros2-connect", action="append", default=[], metavar="ENDPOINT",
                     help="the robot's Zenoh router (default: tcp/localhost:7447)")
    ros.add_argument("--ros2-publish", action="store_true",
                     help="publish the complete map and teammates' tf to the ROS 2 graph")
    ros.add_argument("--ros2-domain", type=number(int, 0, 232), default=0,
                     help="ROS_DOMAIN_ID (default: 0)")
    add_dam_stream_options(p)
    enable_config(p, run)


def read_team_key(path: Path | None) -> bytes:
    """The team key from a file or ``$MRGS_TEAM_KEY``.

    Raises:
        ConfigError: No key, unreadable file, or a key shorter than 16 bytes.
    """
    where = "$MRGS_TEAM_KEY"
    if path is not None:
        where = f"team key file {path}"
        try:
            key = path.read_bytes().strip()
        except OSError as exc:
            raise ConfigError(f"cannot read {where}: {exc.strerror or exc}") from None
    else:
        env = os.environ.get("MRGS_TEAM_KEY")
        if not env:
            raise ConfigError("no team key: pass --team-key-file or set MRGS_TEAM_KEY "
                              "(every message is signed with it)")
        key = env.encode()
    if len(key) < 16:
        raise ConfigError(f"{where}: team key must be at least 16 bytes, got {len(key)}")
    return key


def _run_spec(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise ConfigError(f"--run must look like I/N (e.g. 0/3), got {text!r}") from None
    return (i, n)


def _zenoh_extra(entries: list[str]) -> dict[str, Any]:
    """``PATH=JSON`` strings as Zenoh config entries.

    Raises:
        ConfigError: An entry lacks ``=`` or its value is not JSON.
    """
    out: dict[str, Any] = {}
    for entry in entries:
        path, sep, value = entry.partition("=")
        if not sep or not path:
            raise ConfigError(f"--zenoh-config must look like PATH=JSON, got {entry!r}")
        try:
            out[path] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--zenoh-config {path}: value is not JSON ({exc})") from None
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs robot``."""
    from mrgs.identity import check_robot_id, default_robot_id
    from mrgs.node.launch import StopSignals, watch_parent
    from mrgs.node.poses import PosePolicy
    from mrgs.node.robot import NodeConfig, RobotNode
    from mrgs.node.sources import load_source, parse_source
    from mrgs.transport import ZenohOptions, ZenohTransport

    robot_id = check_robot_id(args.robot_id or default_robot_id())
    key = read_team_key(args.team_key_file)
    dam, stream = dam_policy(args), stream_config(args)
    if args.out is not None:
        output_dir(args.out, "--out")
    if args.mode != "central" and not args.source:
        raise ConfigError(f"a {args.mode} robot needs --source")
    source: Any = None
    closers: list[Callable[[], None]] = []
    if args.mode != "central":
        spec = parse_source(args.source, topic=args.topic, every=args.every,
                            run=_run_spec(args.run))
        if spec.kind == "ros2":
            from mrgs.ros2 import open_ros2_source

            source = open_ros2_source(args.source, tf=args.tf, options=_ros2_options(args),
                                      domain_id=args.ros2_domain)
            closers.append(source.close)
        else:
            source = load_source(spec, frame_id=f"{robot_id}/map")
    live = args.mode != "central" and parse_source(args.source).kind == "ros2"
    cfg = NodeConfig(
        robot_id=robot_id, team=args.team, key=key, mode=args.mode, out=args.out,
        speed=0.0 if live else args.speed, reference=args.reference, method=args.method,
        dam=dam, stream=stream,
        poses=PosePolicy(rate=args.pose_rate, heartbeat=args.pose_heartbeat),
        footprint_radius=args.footprint_radius, share_deadline=args.share_deadline,
        skip_empty=args.skip_empty,
    )
    options = ZenohOptions(listen=tuple(args.listen), connect=tuple(args.connect),
                           multicast_scouting=not args.no_multicast,
                           lease_ms=int(args.lease * 1000),
                           extra=_zenoh_extra(args.zenoh_config))
    signals = StopSignals().install()   # before the session: a stop during set-up is kept
    watch_parent(signals)                # launched by a team launcher: end with it
    try:
        with ZenohTransport(options) as transport:
            from mrgs.codec.warm import warm_codecs

            warm_codecs()  # before the source starts: no map update waits for the JIT
            node = RobotNode(cfg, transport, source)
            if args.ros2_publish:
                closers.append(_publish_to_ros2(node, args))
            if args.dashboard:
                closers.append(_serve_dashboard(transport, args.team, key, args.port))
            _run_node(node, robot_id, args, signals)
    finally:
        for close in closers:
            close()
        signals.restore()
    return 0


def _ros2_options(args: argparse.Namespace) -> Any:
    from mrgs.transport import ZenohOptions

    return ZenohOptions(connect=tuple(args.ros2_connect or ["tcp/localhost:7447"]),
                        multicast_scouting=False)


def _publish_to_ros2(node: Any, args: argparse.Namespace) -> Callable[[], None]:
    """Publish every new complete map and its alignments to ROS 2, and the team's poses
    at the pose rate stamped with their own time; returns a closer."""
    from mrgs.node.fusion_worker import FusionResult
    from mrgs.ros2 import Ros2MapPublisher, open_session
    from mrgs.ros2.periodic import PeriodicTf

    pub = Ros2MapPublisher(open_session(_ros2_options(args)), domain_id=args.ros2_domain,
                           own_session=True)

    def on_result(res: FusionResult, poses: dict[str, Pose2]) -> None:
        pub.publish_team(res.complete.grid, dict(res.complete.transforms), {})

    node.listeners.append(on_result)
    tf = PeriodicTf(pub, lambda: node.team_poses_now()[1], rate=node.cfg.poses.rate).start()

    def close() -> None:
        tf.close()
        pub.close()

    return close


def _serve_dashboard(transport: Any, team: str, key: bytes, port: int) -> Callable[[], None]:
    """The dashboard of what this robot hears, served while it runs; returns a closer."""
    from mrgs.dashboard import DashboardState, TransportSource, serve

    state = DashboardState(team)
    server = serve(state, port=port, sources=[TransportSource(transport, team, key,
                                                               state).start()])
    print(f"dashboard: {server.url}", flush=True)
    return server.stop


#: Seconds a stopping robot waits for the fusion in progress, so that it exits within 2 s.
STOP_GRACE = 1.0
#: Seconds after a stop request past which the robot process ends however its shutdown
#: stands (a mission's robots must all be gone 5 s after the mission is stopped).
STOP_DEADLINE = 4.0


def _run_node(node: Any, robot_id: str, args: argparse.Namespace,
              signals: StopSignals) -> None:
    """Run the node until a stop signal (SIGTERM, SIGINT, SIGHUP) or ``--duration``."""
    from mrgs.node.launch import end_within

    def stop() -> None:
        node.stop(grace=STOP_GRACE)
        end_within(STOP_DEADLINE)

    signals.then(stop)
    log.info("robot %s (%s) in team %s", robot_id, args.mode, args.team)
    node.run(duration=args.duration)
    if node.source_error is not None:
        raise node.source_error
