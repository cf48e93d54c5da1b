"""Fuzzed user inputs through the command line, in-process (issue 13): a bounded CI subset.

The cases come from the mutator of ``tools/fuzz_inputs.py`` (the full run:
``python tools/fuzz_inputs.py --count 1000``). Each one is written into a
temporary folder and run with :func:`hocil.cli.main`; its outcome must be a
clean rejection (the exit code of the input's kind, stderr naming the mutated
file, no traceback) or, for an input that may be valid, a clean run. Every
regression input of ``tests/data/fuzz/`` (one per failure signature the fuzzer
found, described in its ``case.json``) must be rejected cleanly.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import signal
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from hocil.cli import main

ROOT = Path(__file__).resolve().parents[1]
REGRESSIONS = ROOT / "tests" / "data" / "fuzz"
SEED = 13
#: Seconds before an in-process run counts as a hang.
TIMEOUT = 30.0


def _load_tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fuzz_inputs", ROOT / "tools" / "fuzz_inputs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_inputs"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


fz = _load_tool()

#: The CI subset: (family, mutation class, command). Every class of world files,
#: and the classes of the other inputs that a loader must refuse before running.
CI_CLASSES: tuple[tuple[str, str, str], ...] = (
    *(("world", klass, "plan") for klass in fz.FAMILY_CLASSES["world"]),
    *(
        ("scenario", klass, "run")
        for klass in ("non_utf8", "deep_nesting", "huge_int", "duplicate_key", "wrong_type")
    ),
    *(
        ("moveit", klass, "bench")
        for klass in ("non_utf8", "alias_bomb", "huge_int", "far_obstacle", "number_range")
    ),
    ("robot", "urdf_corrupt", "plan"),
    ("robot", "srdf_corrupt", "plan"),
    ("mesh", "mesh_stl", "plan"),
    ("mesh", "mesh_obj", "plan"),
    ("mesh", "mesh_path", "plan"),
    ("path", "path_long", "plan"),
    ("path", "path_special", "plan"),
    *(("demos", klass, "learn") for klass in fz.FAMILY_CLASSES["demos"]),
    *(("model", klass, "run") for klass in fz.FAMILY_CLASSES["model"]),
)
#: Case numbers tried per class: the first that must be refused is the CI case.
CANDIDATES = 12


class _Timeout(BaseException):  # not an Exception: main() catches those
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Timeout


def run_cli(argv: Sequence[str], capsys: pytest.CaptureFixture[str]) -> Any:
    """Run ``hocil argv`` in-process; a traceback escaping :func:`main` goes to stderr."""
    extra = ""
    timed_out = False
    code: int | None
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIMEOUT)
    start = time.perf_counter()
    try:
        code = int(main(list(argv)))
    except _Timeout:
        code, timed_out = None, True
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except Exception:
        code, extra = 1, traceback.format_exc()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    captured = capsys.readouterr()
    return fz.RunResult(
        code, captured.out, captured.err + extra, time.perf_counter() - start, timed_out
    )


def _message(case: Any, outcome: str, result: Any) -> str:
    tail = "\n".join(result.stderr.strip().splitlines()[-6:])
    return (
        f"{case.family}/{case.klass} ({case.detail}; expected: {case.expect}) -> {outcome}, "
        f"exit {result.code}\n  hocil {' '.join(case.argv)}\n  stderr:\n{tail}"
    )


@pytest.fixture(scope="module")
def maker(tmp_path_factory: pytest.TempPathFactory) -> Any:
    work = tmp_path_factory.mktemp("fuzz")
    bases = fz.Bases.build(work / "_bases", SEED, generate_moveit=False)
    return fz.CaseMaker(bases, work, SEED, fz.COMMANDS)


def _ci_case(maker: Any, number: int, family: str, klass: str, command: str) -> Any:
    """The first of :data:`CANDIDATES` cases of the class that must be refused."""
    first = None
    for k in range(CANDIDATES):
        case = maker.make(1000 * number + k, pair=(family, klass), command=command)
        first = first or case
        if case.expect == "reject":
            return case
    return first


@pytest.mark.parametrize(
    ("family", "klass", "command"),
    CI_CLASSES,
    ids=[f"{f}-{k}" for f, k, _ in CI_CLASSES],
)
def test_fuzzed_input_is_rejected_cleanly(
    maker: Any, family: str, klass: str, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    number = CI_CLASSES.index((family, klass, command))
    case = _ci_case(maker, number, family, klass, command)
    result = run_cli(case.argv, capsys)
    outcome = fz.classify(case, result)
    message = _message(case, outcome, result)
    assert "Traceback" not in result.stderr and "internal error in" not in result.stderr, message
    assert outcome not in ("traceback", "crash", "hang"), message
    if case.expect == "reject":
        assert result.code in fz.expected_codes(case), message
        assert fz.names_file(result.stderr, case.blame), message
        assert outcome == "reject", message
    else:
        assert outcome in ("reject", "accept"), message


# ----------------------------------------------------------------- regression files
REGRESSION_DIRS = sorted(p.parent for p in REGRESSIONS.glob("*/case.json"))


def _expand(value: str, here: Path, tmp: Path) -> str:
    """``{here}`` (the case's folder), ``{root}`` (the repository), ``{tmp}`` (a scratch folder)."""
    return (
        value.replace("{here}", str(here)).replace("{root}", str(ROOT)).replace("{tmp}", str(tmp))
    )


def test_every_regression_case_is_described() -> None:
    assert REGRESSION_DIRS, f"no regression cases in {REGRESSIONS}"
    for folder in REGRESSION_DIRS:
        spec = json.loads((folder / "case.json").read_text())
        assert {"argv", "codes", "blame", "signature"} <= set(spec), folder


@pytest.mark.parametrize("folder", REGRESSION_DIRS, ids=[p.name for p in REGRESSION_DIRS])
def test_regression_input_is_rejected_cleanly(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = json.loads((folder / "case.json").read_text())
    if spec.get("expand"):  # files that name other files by absolute path: a copy, expanded
        copy = tmp_path / "case"
        shutil.copytree(folder, copy, symlinks=True)
        for name in spec["expand"]:
            (copy / name).write_text(_expand((copy / name).read_text(), copy, tmp_path))
    else:
        copy = folder
    for name in spec.get("fifos", []):  # a FIFO cannot be committed: it is made here
        os.mkfifo(tmp_path / name)
    for name, target in spec.get("symlinks", {}).items():  # nor a path that must not exist
        (tmp_path / name).symlink_to(target)
    result = run_cli([_expand(a, copy, tmp_path) for a in spec["argv"]], capsys)
    tail = "\n".join(result.stderr.strip().splitlines()[-6:])
    message = f"{folder.name} ({spec['signature']}): exit {result.code}\n  stderr:\n{tail}"
    assert not result.timed_out, message
    assert "Traceback" not in result.stderr and "internal error in" not in result.stderr, message
    assert result.code in spec["codes"], message
    assert fz.names_file(result.stderr, _expand(spec["blame"], copy, tmp_path)), message
