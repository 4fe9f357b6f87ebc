"""One YAML config file per command: ``--config FILE.yaml`` and ``--print-config``.

Built from the command's own argparse parser, so the file takes every option the flags
take, under the same names (the long flag without its dashes; ``_`` may stand for
``-``), and each value is checked by the same ``type=`` and ``choices`` as the flag:

.. code-block:: yaml

    team: lab
    source: runs/robot1.bag
    speed: 2.0
    connect: [tcp/10.0.0.2:7447, tcp/10.0.0.3:7447]
    no-multicast: true

A flag given on the command line overrides the file (a repeatable flag given there
replaces the file's whole list). A key the command does not know is an error that names
it and the closest known key. ``--print-config`` prints the options the command would
run with (file and flags resolved) as such a file, which reproduces the same run.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from mrgs.errors import ConfigError

__all__ = ["ConfiguredCommand", "enable_config"]

#: Namespace attribute holding the destinations given as flags on the command line.
_GIVEN = "_flags_given"
_OWN = frozenset({"help", "config", "print_config"})
_RECORDING: dict[type[argparse.Action], type[argparse.Action]] = {}


def _recording(cls: type[argparse.Action]) -> type[argparse.Action]:
    """``cls``, also noting in the namespace that its destination was given as a flag."""
    if cls not in _RECORDING:
        def call(self: argparse.Action, parser: argparse.ArgumentParser,
                 namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
            cls.__call__(self, parser, namespace, values, option_string)
            given = getattr(namespace, _GIVEN, None)
            if given is None:
                given = set()
                setattr(namespace, _GIVEN, given)
            given.add(self.dest)

        _RECORDING[cls] = type(f"Recorded{cls.__name__}", (cls,), {"__call__": call})
    return _RECORDING[cls]


def _name(action: argparse.Action) -> str:
    longs = [o for o in action.option_strings if o.startswith("--")]
    return (longs[0] if longs else action.option_strings[0]).lstrip("-")


def _is_flag(action: argparse.Action) -> bool:
    return action.nargs == 0


def _is_list(action: argparse.Action) -> bool:
    return isinstance(action, argparse._AppendAction) or action.nargs in ("+", "*")


class ConfiguredCommand:
    """A command's ``func`` that first applies ``--config`` and ``--print-config``.

    Args:
        parser: The command's parser (every option it holds is a config key).
        run: The command itself, called with the resolved namespace.
    """

    def __init__(self, parser: argparse.ArgumentParser,
                 run: Callable[[argparse.Namespace], int]) -> None:
        self.parser = parser
        self.run = run
        self.options = {_name(a): a for a in parser._actions
                        if a.option_strings and a.dest not in _OWN}
        for action in self.options.values():
            action.__class__ = _recording(type(action))

    def __call__(self, args: argparse.Namespace) -> int:
        resolved = self.resolve(args)
        if resolved.print_config:
            sys.stdout.write(self.dump(resolved))
            return 0
        return self.run(resolved)

    def resolve(self, args: argparse.Namespace) -> argparse.Namespace:
        """``args`` with the config file's values wherever no flag was given.

        Raises:
            ConfigError: The file cannot be read, is not a YAML mapping, names an
                unknown option or holds a value the option does not take.
        """
        given: set[str] = getattr(args, _GIVEN, None) or set()
        out = argparse.Namespace(**{k: v for k, v in vars(args).items() if k != _GIVEN})
        if args.config is not None:
            for dest, value in self.load(Path(args.config)):
                if dest not in given:
                    setattr(out, dest, value)
        return out

    def load(self, path: Path) -> Iterator[tuple[str, Any]]:
        """(destination, typed value) for every key of the config file at ``path``."""
        import yaml

        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
            raise ConfigError(f"--config {path}: cannot read: {why or exc}") from None
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            where = getattr(exc, "problem_mark", None)
            at = f" (line {where.line + 1})" if where is not None else ""
            problem = getattr(exc, "problem", None) or exc
            raise ConfigError(f"--config {path}: not valid YAML{at}: {problem}") from None
        if doc is None:
            return
        if not isinstance(doc, dict):
            raise ConfigError(f"--config {path}: expected a mapping of option: value, "
                              f"got a {type(doc).__name__}")
        for key, value in doc.items():
            name = str(key).replace("_", "-")
            action = self.options.get(name)
            if action is None:
                near = difflib.get_close_matches(name, list(self.options), n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                raise ConfigError(f"--config {path}: unknown option {key!r}{hint}")
            yield action.dest, self._typed(action, value, f"--config {path}: {key}")

    def _typed(self, action: argparse.Action, value: Any, where: str) -> Any:
        if value is None:
            return action.default
        if _is_flag(action):
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: expected true or false, got {value!r}")
            return action.const if value else action.default
        if _is_list(action):
            items = value if isinstance(value, list) else [value]
            return [self._scalar(action, v, where) for v in items]
        return self._scalar(action, value, where)

    @staticmethod
    def _scalar(action: argparse.Action, value: Any, where: str) -> Any:
        if isinstance(value, dict | list | bool):
            raise ConfigError(f"{where}: expected one value, got {value!r}")
        convert: Callable[[str], Any] = action.type if callable(action.type) else str
        try:
            typed = convert(str(value))
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: invalid value {value!r}") from None
        if action.choices is not None and typed not in action.choices:
            choices = ", ".join(map(str, action.choices))
            raise ConfigError(f"{where}: {typed!r} is not one of {choices}")
        return typed

    def dump(self, args: argparse.Namespace) -> str:
        """Every option of ``args`` as a config file (YAML) that reproduces it."""
        import yaml

        doc = {name: _plain(getattr(args, a.dest)) for name, a in self.options.items()}
        head = (f"# {self.parser.prog} options (--config FILE); flags given on the "
                "command line override them\n")
        return head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=False)


def _plain(value: Any) -> Any:
    """``value`` as plain YAML data (paths as strings, tuples as lists)."""
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def enable_config(parser: argparse.ArgumentParser,
                  run: Callable[[argparse.Namespace], int]) -> ConfiguredCommand:
    """Add ``--config`` and ``--print-config`` to ``parser`` and make it run ``run``.

    Call it after every other option has been added: those are the config keys.
    """
    parser.add_argument("--config", type=Path, metavar="FILE.yaml",
                        help="read options from this YAML file (keys: the long option "
                             "names; flags on the command line override it)")
    parser.add_argument("--print-config", action="store_true",
                        help="print the resolved options as a config file and exit")
    command = ConfiguredCommand(parser, run)
    parser.set_defaults(func=command)
    return command
