"""``mrgs mission``: the main job — a team of robot processes from one dataset."""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path
from typing import Any

from mrgs.cli.args import number, output_dir, output_file, port
from mrgs.cli.config import enable_config
from mrgs.cli.node_options import add_dam_stream_options, robot_passthrough

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    """Add ``mrgs mission``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "mission", help="run a whole team of robot processes on this machine",
        description=(
            "Launch N robot processes (each with its own Zenoh session on loopback) from one "
            "dataset, wait for the replay to end and the team to converge, and write a "
            "report plus every robot's complete map. Default dataset: the seed's 3-robot "
            "ISR corridor GMapping bags, bundled in the package."),
    )
    p.add_argument("--dataset", default="isr_small",
                   help="isr_small, arena, isr_small-{gmapping,hector,karto}, "
                        "arena-{gmapping,hector,karto}, a folder of bags, or a CARMEN log "
                        "(split into --robots runs)")
    p.add_argument("--robots", type=number(int, 1),
                   help="number of map-producing robots (default: the dataset's, 3 for a log)")
    p.add_argument("--mode", choices=("distributed", "central", "mixed"),
                   default="distributed")
    p.add_argument("--speed", type=number(float, 0), default=4.0,
                   help="replay speed factor (default: 4)")
    p.add_argument("--out", type=Path, default=Path("mission"), help="output folder")
    p.add_argument("--json", type=Path, help="write the report as JSON")
    p.add_argument("--timeout", type=number(float, 0, above=True), default=None,
                   help="seconds to wait for convergence after the replay (default: 40 per "
                        "robot, at least 120: every robot's final full re-alignment shares "
                        "this machine's cores)")
    p.add_argument("--every", type=number(int, 1), default=25,
                   help="CARMEN logs: a map every K scans")
    p.add_argument("--method", default="auto", help="alignment method")
    p.add_argument("--dashboard", action="store_true",
                   help="serve the live dashboard while the mission runs")
    p.add_argument("--port", type=port, default=8765,
                   help="dashboard port on 127.0.0.1 (default: 8765; 0 = any free port)")
    p.add_argument("--linger", type=number(float, 0), default=0.0,
                   help="keep serving the dashboard this many seconds after the mission")
    p.add_argument("--idle", type=number(float, 0), default=0.0, metavar="SECONDS",
                   help="keep the team running this long after convergence and report "
                        "each robot's idle bytes per second")
    add_dam_stream_options(p)
    enable_config(p, run)


def run(args: argparse.Namespace) -> int:
    """Run ``mrgs mission``."""
    from rich.console import Console

    from mrgs.node.launch import StopSignals
    from mrgs.node.mission import Mission, MissionConfig

    output_dir(args.out, "--out")
    output_file(args.json, "--json")
    cfg = MissionConfig(dataset=args.dataset, robots=args.robots, mode=args.mode,
                        speed=args.speed, out=args.out,
                        timeout=args.timeout if args.timeout is not None
                        else max(120.0, 40.0 * (args.robots or 3)),
                        every=args.every, method=args.method,
                        robot_args=robot_passthrough(args))
    console = Console(stderr=True)
    mission = Mission(cfg)
    console.print(f"mission: {len(mission.plans)} robots "
                  f"({', '.join(f'{p.robot_id}:{p.mode}' for p in mission.plans)}), "
                  f"team {mission.team}, output {cfg.out}")
    t0 = time.monotonic()
    server = _dashboard(args, mission, console)
    signals = StopSignals().install()   # SIGTERM, SIGINT, SIGHUP: stop the robots, report
    signals.then(mission.launcher.terminate)   # at once, even while this thread is busy
    converged, reason, replay_end, idle = False, "not started", None, None
    try:
        mission.start()
        converged, reason, replay_end = _watch(mission, signals.event, console)
        if converged and args.idle > 0:
            idle = _idle(mission, args.idle, signals.event)
    finally:
        mission.stop()
        signals.restore()
    if signals.event.is_set() and not converged:
        reason = "interrupted"
        console.print(f"mission: {signals.name}: robots stopped")
    report = mission.report(converged, reason, time.monotonic() - t0, idle)
    report.signal = signals.name
    report.replay_end_s = None if replay_end is None else round(replay_end - t0, 3)
    plots = write_plots(mission)
    (cfg.out / "report.json").write_text(json.dumps(report.to_dict(), indent=2))
    _print_report(report, plots)
    if args.json:
        args.json.write_text(json.dumps(report.to_dict(), indent=2))
    if server is not None:
        if args.linger > 0 and not signals.event.is_set():
            console.print(f"dashboard stays up {args.linger:.0f} s more: {server.url}")
            time.sleep(args.linger)
        server.stop()
    if signals.signum is not None and not converged:
        return 128 + signals.signum
    return 0 if converged else 1


def _dashboard(args: argparse.Namespace, mission: Any, console: Any) -> Any:
    """The live dashboard over the robots' status folders, if ``--dashboard``."""
    if not args.dashboard:
        return None
    from mrgs.dashboard import DashboardState, StatusFolderSource, serve

    state = DashboardState(mission.team)
    mission.cfg.out.mkdir(parents=True, exist_ok=True)
    server = serve(state, port=args.port,
                   sources=[StatusFolderSource([mission.cfg.out], state).start()])
    console.print(f"dashboard: {server.url}")
    return server


def _watch(mission: Any, stop: threading.Event, console: Any
           ) -> tuple[bool, str, float | None]:
    """Follow the team until it converges, a robot dies, ``stop`` is set or the timeout
    after the replay's end runs out: ``(converged, reason, replay end)`` (monotonic s)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from mrgs.node.mission import convergence

    converged, reason = False, "not started"
    replay_end: float | None = None
    n = len(mission.plans)
    with Progress(TextColumn("{task.description}"), BarColumn(),
                  TextColumn("{task.fields[why]}"), TimeElapsedColumn(),
                  console=console, transient=False) as bar:
        task = bar.add_task("replaying", total=n, why="")
        while not stop.is_set():
            statuses = mission.statuses()
            done = sum(1 for p in mission.plans
                       if (s := statuses.get(p.robot_id)) is not None and s.source_done)
            dead = mission.dead()
            if dead:
                return False, f"robot process(es) exited: {', '.join(dead)}", replay_end
            converged, reason = convergence(statuses, mission.plans)
            bar.update(task, completed=done, why=reason or "converged",
                       description="converging" if done == n else "replaying")
            if done == n and replay_end is None:
                replay_end = time.monotonic()
            if converged:
                break
            if replay_end is not None and time.monotonic() - replay_end > mission.cfg.timeout:
                reason = f"did not converge within {mission.cfg.timeout:.0f} s: {reason}"
                break
            stop.wait(0.5)
    return converged, reason, replay_end


def _print_report(report: Any, plots: list[Any]) -> None:
    """The robots' table, the traffic table, the latency line and the plots written."""
    from rich.console import Console
    from rich.table import Table

    ok = report.converged
    table = Table(title=f"mission {'converged' if ok else 'NOT converged'}"
                  f"{'' if ok else ': ' + report.reason}")
    for col in ("robot", "mode", "sent B", "received B", "vs raw", "vs seed LZ4",
                "fusions ok/rej", "placed"):
        table.add_column(col)
    for rid, r in report.robots.items():
        if not r.get("reported", True):
            table.add_row(rid, r["mode"], "-", "-", "-", "-", "-", "no status")
            continue
        table.add_row(rid, r["mode"], f"{r['bytes_sent']:,}", f"{r['bytes_received']:,}",
                      _x(r["saving_vs_raw"]), _x(r["saving_vs_seed"]),
                      f"{r['fusions_accepted']}/{r['fusions_rejected']}",
                      ",".join(r["placed"]))
    Console().print(table)
    Console().print(traffic_table(report))
    lat = report.latency_s
    print(f"update-to-inclusion latency: p50 {_s(lat.get('p50'))}, p95 {_s(lat.get('p95'))} "
          f"over {int(lat.get('n') or 0)} updates; mission took {report.duration_s:.1f} s")
    for p in plots:
        print(f"plot: {p}")


def _idle(mission: Any, seconds: float, stop: threading.Event
          ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Statuses at convergence and ``seconds`` later (the team left running, idle)."""
    before = mission.statuses()
    end = time.monotonic() + seconds
    while time.monotonic() < end and not mission.dead() and not stop.is_set():
        stop.wait(min(0.5, max(0.0, end - time.monotonic())))
    stop.wait(2.5)  # one more status write (every 2 s) covering the whole interval
    return before, mission.statuses()


def traffic_table(report: Any) -> Any:
    """Bytes sent per channel and robot, the idle rate, and the team against the seed."""
    from rich.table import Table

    from mrgs.node.traffic import CHANNELS

    t = report.traffic
    ratio = t.get("seed_over_sent")
    title = (f"traffic: {t.get('bytes_sent', 0):,} B sent, all channels; seed crop+LZ4 maps "
             f"{t.get('map_bytes_seed_lz4', 0):,} B ({_x(ratio)} fewer)")
    table = Table(title=title)
    for col in ("robot", *CHANNELS, "framing", "idle B/s"):
        table.add_column(col, justify="right")
    for rid, r in report.robots.items():
        if not r.get("reported", True):
            continue
        by = r.get("bytes_sent_by_channel", {})
        idle = r.get("idle_bytes_per_s")
        table.add_row(rid, *(f"{by.get(c, 0):,}" for c in CHANNELS),
                      f"{r.get('overhead_bytes', 0):,}", "-" if idle is None else f"{idle:.1f}")
    p = report.pose_latency_s
    table.caption = (f"pose delivery: p50 {_s(p.get('p50'))}, p95 {_s(p.get('p95'))} over "
                     f"{int(p.get('n') or 0)} poses")
    return table


def write_plots(mission: Any) -> list[Path]:
    """Static report plots: bytes over time per robot, compression, every complete map."""
    from mrgs.dashboard.report import plot_bytes, plot_compression
    from mrgs.errors import MrgsError

    out = mission.cfg.out / "report"
    out.mkdir(parents=True, exist_ok=True)
    statuses = mission.statuses()
    written: list[Path] = []
    for name, plot in (("bytes.png", plot_bytes), ("compression.png", plot_compression)):
        try:
            written.append(plot(statuses, out / name))
        except MrgsError as exc:
            print(f"plot {name} not written: {exc}")
    for robot, st in sorted(statuses.items()):
        src = mission.cfg.out / robot / "complete.png"
        if st.complete is not None and src.exists():
            dst = out / f"complete_{robot}.png"
            dst.write_bytes(src.read_bytes())
            written.append(dst)
    return written


def _x(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}x"


def _s(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f} s"
