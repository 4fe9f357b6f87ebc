"""mrgs against an rmw_zenoh client written by someone else: ``zenoh-ros2-sdk``.

Topology as on a ROS 2 robot: a Zenoh router (``rmw_zenohd``'s role), the SDK's session
and one unmodified ``mrgs robot --source ros2:/robot1/map --ros2-publish`` process, all
peers of that router. The SDK publishes a GMapping map of the seed's ISR corridor with
REP 105 namespaced frames (``map -> robot1/odom -> robot1/base_link``), which mrgs must
turn into its map and a pose without any frame option; mrgs publishes its complete map
and the team's tf back, which the SDK must decode cell for cell.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mrgs.errors import DataError
from mrgs.geometry import Pose2
from mrgs.grid import OccupancyGrid
from mrgs.io.bag import read_tf
from mrgs.io.mapfile import load_map
from mrgs.io.rosmsg import StampedTransform
from mrgs.status import RobotStatus

from ..waiting import wait_until
from .sdk import free_port, offline_sdk, open_router
from .test_robot_e2e import bag, last_map

pytestmark = pytest.mark.slow

TIMEOUT = 90.0
GRID = "nav_msgs/msg/OccupancyGrid"
TF = "tf2_msgs/msg/TFMessage"


def namespaced_tf(stamp: float) -> list[StampedTransform]:
    """The bag's tf near ``stamp`` with the robot's frames under ``robot1/``."""
    def name(f: str) -> str:
        return f if f == "map" else f"robot1/{f}"
    return [StampedTransform(name(t.parent), name(t.child), t.stamp, t.pose)
            for t in read_tf(bag()).transforms() if abs(t.stamp - stamp) <= 1.0]


class SdkRobot:
    """The SDK side: a SLAM node's map and tf out, the team's result in."""

    def __init__(self, sdk: Any, port: int) -> None:
        self.sdk = sdk
        self.maps: list[Any] = []
        self.tf: list[Any] = []
        self.tf_static: list[Any] = []
        self._lock = threading.Lock()
        kw = {"router_ip": "127.0.0.1", "router_port": port, "node_name": "slam_toolbox",
              "namespace": "/robot1"}
        # Subscribers first: the SDK's late-joiner query mangles multi-segment topics.
        self.subs = [
            sdk.ROS2Subscriber("/mrgs/complete_map", GRID, self._keep(self.maps), **kw),
            sdk.ROS2Subscriber("/tf", TF, self._keep(self.tf), **kw),
            sdk.ROS2Subscriber("/tf_static", TF, self._keep(self.tf_static), **kw),
        ]
        self.map_pub = sdk.ROS2Publisher("/robot1/map", GRID, **kw)
        self.tf_pub = sdk.ROS2Publisher("/tf", TF, **kw)
        self.types = self.map_pub.session_mgr.store.types

    def _keep(self, into: list[Any]) -> Any:
        def keep(msg: Any) -> None:
            with self._lock:
                into.append(msg)
        return keep

    def _header(self, stamp: float, frame: str) -> Any:
        t = self.types
        sec = int(stamp)
        return t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=int((stamp - sec) * 1e9)),
            frame_id=frame)

    def publish_map(self, grid: OccupancyGrid, stamp: float) -> None:
        t = self.types
        o = grid.origin
        origin = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=o.x, y=o.y, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=float(np.sin(o.theta / 2)), w=float(np.cos(o.theta / 2))))
        info = t["nav_msgs/msg/MapMetaData"](
            map_load_time=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
            resolution=grid.resolution, width=grid.width, height=grid.height, origin=origin)
        self.map_pub.publish(header=self._header(stamp, "map"), info=info,
                             data=grid.data.reshape(-1).astype(np.int8))

    def publish_tf(self, transforms: list[StampedTransform]) -> None:
        t = self.types
        msgs = [t["geometry_msgs/msg/TransformStamped"](
            header=self._header(tr.stamp, tr.parent), child_frame_id=tr.child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=tr.pose.x, y=tr.pose.y, z=0.0),
                rotation=t["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=float(np.sin(tr.pose.theta / 2)),
                    w=float(np.cos(tr.pose.theta / 2)))))
            for tr in transforms]
        self.tf_pub.publish(transforms=msgs)

    def received(self) -> tuple[list[Any], list[Any], list[Any]]:
        with self._lock:
            return list(self.maps), list(self.tf), list(self.tf_static)

    def close(self) -> None:
        for e in (self.map_pub, self.tf_pub, *self.subs):
            e.close()


def _grid(msg: Any) -> OccupancyGrid:
    """The SDK's decoded OccupancyGrid as an mrgs grid (rows bottom-up, as ROS)."""
    info = msg.info
    q = info.origin.orientation
    theta = 2.0 * float(np.arctan2(q.z, q.w))
    data = np.asarray(msg.data, np.int8).reshape(info.height, info.width)
    return OccupancyGrid(data, float(info.resolution), Pose2(
        float(info.origin.position.x), float(info.origin.position.y), theta))


def _pose(tr: Any) -> Pose2:
    r = tr.transform.rotation
    return Pose2(float(tr.transform.translation.x), float(tr.transform.translation.y),
                 2.0 * float(np.arctan2(r.z, r.w)))


class Router:
    """A Zenoh router on a free loopback port."""

    def __init__(self) -> None:
        self.port = free_port()
        self.session = open_router(self.port)

    def ros_tokens(self) -> list[str]:
        """The ROS graph's liveliness tokens the router knows now."""
        replies = self.session.liveliness().get("@ros2_lv/**", timeout=5.0)
        return [str(r.ok.key_expr) for r in replies if r.ok is not None]


@pytest.fixture
def router() -> Iterator[Router]:
    r = Router()
    try:
        yield r
    finally:
        r.session.close()


def test_both_directions_with_an_unmodified_robot_process(
        router: Router, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    want = last_map()
    tf = namespaced_tf(want.stamp)
    key = tmp_path / "team.key"
    key.write_text("0123456789abcdef0123456789abcdef")
    out = tmp_path / "robot1"
    with offline_sdk(tmp_path, monkeypatch, (GRID, TF)) as sdk:
        ros = SdkRobot(sdk, router.port)
        stop = threading.Event()

        def slam_node() -> None:   # the SDK's latched publisher has no cache: repeat
            while not stop.wait(0.5):
                ros.publish_tf(tf)
                ros.publish_map(want.grid, want.stamp)

        ticker = threading.Thread(target=slam_node, daemon=True)
        ticker.start()
        proc = subprocess.Popen(
            [sys.executable, "-m", "mrgs", "robot", "--robot-id", "robot1", "--team", "t",
             "--team-key-file", str(key), "--source", "ros2:/robot1/map", "--ros2-connect",
             f"tcp/127.0.0.1:{router.port}", "--ros2-publish", "--no-multicast", "--out",
             str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        st = None
        try:
            deadline = time.monotonic() + TIMEOUT
            while True:
                assert proc.poll() is None, proc.communicate()[0].decode(errors="replace")
                assert time.monotonic() < deadline, f"status {st}; got {ros.received()}"
                try:
                    st = RobotStatus.read(out / "status.json")
                except DataError:
                    st = None
                maps, dyn, static = ros.received()
                if st is not None and st.pose is not None and st.complete is not None \
                        and st.complete.path and maps and dyn and static:
                    break
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(0.2)   # its exit ends the wait early (asserted above)
            assert any("/mrgs/" in k for k in router.ros_tokens())   # mrgs' ROS 2 node
            proc.terminate()   # SIGTERM: the ROS 2 side leaves the graph, exit 0
            log = proc.communicate(timeout=30)[0].decode(errors="replace")
            assert proc.returncode == 0, log
            assert wait_until(lambda: not [k for k in router.ros_tokens() if "/mrgs" in k],
                              10, 0.2), "mrgs' ROS 2 tokens outlived the process"
        finally:
            stop.set()
            ticker.join(10)
            if proc.poll() is None:
                proc.kill()
            ros.close()
    # SDK -> mrgs: the map, cell for cell, and the pose from namespaced frames, no option.
    held = load_map(out / "maps" / "robot1.yaml")
    assert held.equals(want.grid.crop())   # mrgs keeps maps cropped to their known cells
    assert want.pose is not None and st.pose is not None
    assert abs(st.pose["x"] - want.pose.x) < 1e-6 and abs(st.pose["y"] - want.pose.y) < 1e-6
    # mrgs -> SDK: the complete map, cell for cell as mrgs wrote it, and the team's tf.
    maps, dyn, static = ros.received()
    got = _grid(maps[-1])
    assert maps[-1].header.frame_id == "complete_map"
    complete = load_map(out / "complete.yaml")
    assert np.array_equal(got.data, complete.data)
    assert got.resolution == pytest.approx(complete.resolution)
    assert got.origin.distance(complete.origin)[0] < 1e-6
    align = [tr for m in static for tr in m.transforms if tr.child_frame_id == "robot1/map"]
    assert align and align[-1].header.frame_id == "complete_map"
    poses = [tr for m in dyn for tr in m.transforms if tr.header.frame_id == "robot1/map"]
    assert poses and poses[-1].child_frame_id == "robot1/base_link"
    assert _pose(poses[-1]).distance(want.pose)[0] < 1e-6
