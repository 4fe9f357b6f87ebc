"""`mrgs robot --source ros2:... --ros2-publish` as a real process next to a stand-in ROS 2 node.

The stand-in publishes a SLAM map and tf exactly as rmw_zenoh does; the robot process reads
them, builds its complete map, and publishes it back: the test decodes what arrives on the
rmw_zenoh key of ``/mrgs/complete_map`` with rosbags' CDR and checks the ROS graph tokens.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable
from functools import cache
from importlib.resources import files
from pathlib import Path
from typing import Any

from mrgs.errors import DataError
from mrgs.io.bag import StampedMap, read_maps, read_tf
from mrgs.io.rosmsg import cdr_to_grid
from mrgs.ros2.keys import topic_key
from mrgs.status import RobotStatus

from .standin import Ros2Standin

TIMEOUT = 60.0


@cache
def last_map() -> StampedMap:
    bag = Path(str(files("mrgs") / "data" / "bags" / "isr_small__isr_small_gmapping__1.bag"))
    return read_maps(bag)[-1]


def test_robot_process_reads_ros2_map_and_publishes_complete_map(
        sessions: Any, token_watch: Callable[..., Any], tmp_path: Path) -> None:
    want = last_map()
    bag = Path(str(files("mrgs") / "data" / "bags" / "isr_small__isr_small_gmapping__1.bag"))
    key_file = tmp_path / "team.key"
    key_file.write_text("0123456789abcdef0123456789abcdef")
    got: list[bytes] = []
    arrived = threading.Event()

    def on_map(sample: Any) -> None:
        got.append(bytes(sample.payload.to_bytes()))
        arrived.set()

    # The stand-in's session plays the robot's Zenoh router: everyone connects to it.
    sub = sessions.robot.declare_subscriber(
        topic_key("/mrgs/complete_map", "nav_msgs/msg/OccupancyGrid", "*"), on_map)
    tokens = token_watch(sessions.robot)
    standin = Ros2Standin(sessions.robot, namespace="/robot1")
    tf = [tr for tr in read_tf(bag).transforms() if abs(tr.stamp - want.stamp) <= 1.0]
    standin.publish_tf(tf)
    standin.publish_map(want.grid)  # latched: the robot starts later and still gets it
    stop = threading.Event()

    def keep_publishing_tf() -> None:  # /tf is not latched: publish it as a robot would
        while not stop.wait(0.5):
            standin.publish_tf(tf)
            standin.publish_map(want.grid)

    ticker = threading.Thread(target=keep_publishing_tf, daemon=True)
    ticker.start()
    out = tmp_path / "robot1"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrgs", "robot", "--robot-id", "robot1", "--team", "t",
         "--team-key-file", str(key_file), "--source", "ros2:/robot1/map",
         "--ros2-connect", sessions.endpoint, "--ros2-publish", "--no-multicast",
         "--out", str(out), "--duration", str(TIMEOUT)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert arrived.wait(TIMEOUT), proc.stdout.read().decode() if proc.poll() else "no map"
        tokens.wait_for(lambda k: "mrgs%complete_map" in k and "/MP/" in k, TIMEOUT)
        done = threading.Event()
        deadline = time.monotonic() + TIMEOUT
        while not done.wait(0.2):
            assert time.monotonic() < deadline, "the robot never reported its pose"
            try:
                st = RobotStatus.read(out / "status.json")
            except DataError:
                continue
            if st.complete is not None and st.complete.placed == ["robot1"] and \
                    st.pose is not None and st.complete.poses:
                break
    finally:
        stop.set()
        ticker.join(10)
        proc.terminate()
        proc.wait(30)
        sub.undeclare()
        standin.close()
    grid = cdr_to_grid(got[-1])
    cropped = want.grid.crop()
    known = grid.known_mask().sum()
    assert abs(int(known) - int(cropped.known_mask().sum())) <= 0.02 * known
    assert abs(grid.resolution - cropped.resolution) < 1e-6
    assert st.map_version is not None and st.map_version >= 1
    assert want.pose is not None and st.pose is not None
    assert abs(st.pose["x"] - want.pose.x) < 1e-3 and abs(st.pose["y"] - want.pose.y) < 1e-3
