"""The ``mrgs`` parser imports only what the command it runs needs."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys

import pytest

from mrgs.cli.bench_cmd import BENCHES, invoked_bench
from mrgs.cli.choices import FUSION_METHODS
from mrgs.cli.main import build_parser, main

#: What building the parser must not load (each costs 0.1-1 s of start-up).
HEAVY = ("cv2", "numba", "zenoh", "scipy", "matplotlib", "mrgs.fusion", "mrgs.bench")


def loaded_after(code: str) -> list[str]:
    """Modules of :data:`HEAVY` (or below them) loaded by ``code`` in a fresh interpreter."""
    probe = (f"import sys\n{code}\nimport json\n"
             f"print(json.dumps(sorted(m for m in sys.modules "
             f"if any(m == h or m.startswith(h + '.') for h in {HEAVY!r}))))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    loaded: list[str] = json.loads(out)
    return loaded


def test_building_the_parser_imports_no_implementation() -> None:
    assert loaded_after("from mrgs.cli.main import build_parser\nbuild_parser()") == []


def test_a_bench_command_imports_only_its_benchmark() -> None:
    loaded = loaded_after("from mrgs.cli.main import build_parser\n"
                          "build_parser(['bench', 'startup', '--runs', '1'])")
    assert loaded == ["mrgs.bench", "mrgs.bench.startup"]


def test_help_of_a_benchmark_is_its_own_parser(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["bench", "startup", "--help"])
    assert done.value.code == 0
    assert "--runs" in capsys.readouterr().out


def test_invoked_bench() -> None:
    assert invoked_bench(["-v", "bench", "tree", "--sizes", "3"]) == "tree"
    assert invoked_bench(["bench", "--help"]) is None
    assert invoked_bench(["merge", "bench"]) is None
    assert invoked_bench(["align", "a.yaml", "b.yaml"]) is None


@pytest.mark.parametrize("name", sorted(BENCHES))
def test_listed_help_is_the_benchmark_modules_own(name: str) -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    importlib.import_module(f"mrgs.bench.{name}").register(sub)
    helps = {a.dest: a.help for a in sub._choices_actions}
    assert helps == {name: BENCHES[name]}


def test_method_choices_are_the_fusion_registry() -> None:
    from mrgs.fusion import METHODS

    assert tuple(METHODS) == FUSION_METHODS
    args = build_parser().parse_args(["align", "a.yaml", "b.yaml", "--method", "features"])
    assert args.method == "features"
