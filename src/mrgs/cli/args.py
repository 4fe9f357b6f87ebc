"""Checked command-line values: numbers argparse validates, output paths made ready early.

Numbers are checked where argparse reads them (``type=``), so a bad ``--port`` is a
usage error (exit status 2) before anything runs. Output paths are checked, and their
folders created, before a command does its work, so a long run never ends in an
unwritable path (exit status 1, one line naming the path).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from mrgs.errors import ConfigError

__all__ = [
    "describe_os_error",
    "number",
    "output_dir",
    "output_file",
    "port",
]


def number(kind: type[int] | type[float], lo: float | None = None, hi: float | None = None,
           *, above: bool = False) -> Callable[[str], int | float]:
    """An argparse ``type`` parsing a finite ``kind`` within ``lo..hi``.

    Args:
        kind: ``int`` or ``float``.
        lo: Smallest allowed value (``None``: unbounded).
        hi: Largest allowed value (``None``: unbounded).
        above: ``lo`` itself is not allowed (the value must be greater).
    """
    if above:
        bound = f"> {lo:g}" if lo is not None else "any"
    elif lo is not None and hi is not None:
        bound = f"within {lo:g}..{hi:g}"
    else:
        bound = f">= {lo:g}" if lo is not None else f"<= {hi:g}"
    what = "an integer" if kind is int else "a number"

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text!r}") from None
        ok = math.isfinite(value)
        ok = ok and (lo is None or (value > lo if above else value >= lo))
        ok = ok and (hi is None or value <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(f"must be {what} {bound}, got {text!r}")
        return value

    parse.__name__ = f"{kind.__name__} {bound}"
    return parse


#: A TCP port (0: the system picks a free one).
port = number(int, 0, 65535)


def describe_os_error(exc: OSError) -> str:
    """``cannot access PATH: reason`` (or the bare reason when no path is known)."""
    reason = exc.strerror or str(exc)
    if exc.filename is None:
        return reason
    where = str(exc.filename)
    if exc.filename2 is not None:
        where += f" -> {exc.filename2}"
    return f"cannot access {where}: {reason}"


def _make_dir(folder: Path, where: str) -> None:
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{where}: {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot create folder {folder}: "
                          f"{exc.strerror or exc}") from None


def output_dir(path: Path, flag: str) -> Path:
    """Create the output folder ``path`` (and its parents) now.

    Raises:
        ConfigError: ``path`` is a file, or the folder cannot be created.
    """
    _make_dir(path, f"{flag} {path}")
    return path


def output_file(path: str | Path | None, flag: str) -> Path | None:
    """Make ready to write the output file ``path``: create its folder now.

    Returns ``None`` for ``None`` (the option was not given).

    Raises:
        ConfigError: ``path`` is a folder, or its folder cannot be created.
    """
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{flag} {p}: is a folder, not a file")
    _make_dir(p.parent, f"{flag} {p}")
    return p
