"""Where mrgs finds data: the bundled demo files and the shared real-data folder.

The bundled files (``mrgs/data/``) ship inside the package so that a fresh
``pip install`` can run the demo. The larger shared collection is found through
the ``MRGS_DATA`` environment variable, falling back to ``../shared/data``
relative to the current directory and to the source checkout.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from mrgs.errors import ConfigError

__all__ = ["bundled", "bundled_dir", "named_log", "shared_data_dir"]

_ENV = "MRGS_DATA"


def bundled_dir() -> Path:
    """The folder of data files shipped inside the package."""
    return Path(str(resources.files("mrgs") / "data"))


def bundled(name: str) -> Path:
    """Path of one bundled data file.

    Raises:
        ConfigError: No such bundled file.
    """
    path = bundled_dir() / name
    if not path.exists():
        names = sorted(p.name for p in bundled_dir().iterdir() if not p.name.startswith("_"))
        raise ConfigError(f"no bundled data file {name!r}; bundled files: {', '.join(names)}")
    return path


def shared_data_dir() -> Path | None:
    """The shared real-data folder, or ``None`` when it cannot be found.

    Looks at ``$MRGS_DATA``, then ``../shared/data`` from the working directory,
    then ``../shared/data`` beside the source checkout.
    """
    env = os.environ.get(_ENV)
    if env:
        p = Path(env).expanduser()
        return p if p.is_dir() else None
    candidates = [Path.cwd() / ".." / "shared" / "data"]
    here = Path(__file__).resolve()
    if len(here.parents) > 3:
        candidates.append(here.parents[3] / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c.resolve()
    return None


def named_log(name: str, logs: Mapping[str, str]) -> Path:
    """A log by its short name (``logs``: name -> path under the shared data) or a path.

    Raises:
        ConfigError: The shared data folder is needed and absent, or no such file.
    """
    if name in logs:
        root = shared_data_dir()
        if root is None:
            raise ConfigError("the shared data folder is needed (set MRGS_DATA)")
        return root / logs[name]
    p = Path(name)
    if not p.exists():
        raise ConfigError(f"no such log {name!r}: use one of {sorted(logs)} or a path")
    return p
