"""``hocil learn KIND (DEMOS ... | --from-world WORLD) --out MODEL [--components K] ...``.

Fits a learner to demonstration files (or to synthetic kinesthetic
demonstrations of a world's planned path, :func:`hocil.pipeline.demos_from_world`)
and saves it as a model file (:mod:`hocil_learn.io`).
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from hocil.cli import arguments
from hocil.cli.exit_codes import EXIT_INVALID_INPUT, EXIT_OK, EXIT_USAGE
from hocil.errors import DemonstrationError, ModelFileError, UnstableModelError
from hocil.pipeline import demos_from_world
from hocil.world import load_world
from hocil_learn.demos import load_demonstrations, save_demonstrations
from hocil_learn.io import FORMAT, MODEL_KINDS, VERSION, fit_model, fit_summary, save_model


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``learn`` subcommand to the subparsers ``sub``."""
    learn = sub.add_parser(
        "learn",
        help="fit a DMP or dynamical system to demonstrations and save it",
        description="Fit a learner to demonstration files (or to synthetic kinesthetic "
        "demonstrations of a world's planned path) and save it as a model file "
        "(hocil_learn.io). Kinds: "
        + "; ".join(f"{name}: {k.description}" for name, k in MODEL_KINDS.items())
        + ".",
    )
    learn.add_argument("kind", choices=tuple(MODEL_KINDS), help="the learner")
    learn.add_argument(
        "demos",
        type=Path,
        nargs="*",
        metavar="DEMOS",
        help="demonstration files (CSV or NPZ, format in hocil_learn/demos.py)",
    )
    learn.add_argument("--out", type=Path, required=True, help="model file to write (.npz)")
    learn.add_argument(
        "--components",
        type=arguments.integer(1, 1000),
        metavar="K",
        help="GMM components (gmm-dmp: 10, ds: 6)",
    )
    learn.add_argument(
        "--kernels",
        type=arguments.integer(1, 10_000),
        metavar="N",
        help="DMP kernels per coordinate (default 50)",
    )
    learn.add_argument(
        "--seed",
        type=arguments.seed(),
        help="random seed: EM initialisation, synthetic demonstrations (and their planner)",
    )
    synth = learn.add_argument_group("synthetic demonstrations")
    synth.add_argument(
        "--from-world",
        type=Path,
        metavar="WORLD",
        help="plan WORLD and demonstrate its end-effector path instead of reading DEMOS",
    )
    synth.add_argument(
        "--demos-count",
        type=arguments.integer(1, 1000),
        metavar="N",
        help="number of demonstrations (default 5)",
    )
    synth.add_argument(
        "--noise",
        type=arguments.real(0.0, 1.0, "m"),
        metavar="STD",
        help="RMS of each demonstration's smooth deviation from the path, m (default 0.01)",
    )
    synth.add_argument(
        "--time", type=arguments.time_limit(), help="planning time limit, s (default: the world's)"
    )
    synth.add_argument(
        "--save-demos",
        type=Path,
        metavar="FILE",
        help="also write the synthetic demonstrations (.csv or .npz)",
    )
    learn.set_defaults(handler=run)
    return learn


def _learn_usage(args: argparse.Namespace) -> str | None:
    """The usage error of ``hocil learn``, if any."""
    spec = MODEL_KINDS.get(args.kind)
    if args.demos and args.from_world is not None:
        return "give DEMOS files or --from-world WORLD, not both"
    if not args.demos and args.from_world is None:
        return "no demonstrations: give DEMOS files or --from-world WORLD"
    if args.from_world is None:
        synthetic = {"--demos-count": args.demos_count, "--noise": args.noise, "--time": args.time}
        synthetic["--save-demos"] = args.save_demos
        given = [flag for flag, value in synthetic.items() if value is not None]
        if given:
            return f"{given[0]} applies only with --from-world"
    for flag, value, default in (
        ("--components", args.components, spec.default_components),
        ("--kernels", args.kernels, spec.default_kernels),
    ):
        if value is not None and default is None:
            return f"{flag} does not apply to {args.kind}"
        if value is not None and value < 1:
            return f"{flag} must be >= 1"
    if args.seed is not None and args.seed < 0:
        return "--seed must be >= 0"
    if args.demos_count is not None and args.demos_count < 1:
        return "--demos-count must be >= 1"
    if args.noise is not None and not (args.noise >= 0 and math.isfinite(args.noise)):
        return "--noise must be finite and >= 0"
    if args.time is not None and not args.time > 0:
        return "--time must be positive"
    return None


def run(args: argparse.Namespace) -> int:
    """Run ``hocil learn``; returns the exit code (bad input raises, see :mod:`hocil.cli`)."""
    usage = _learn_usage(args)
    if usage is not None:
        print(f"hocil learn: {usage}", file=sys.stderr)
        return EXIT_USAGE
    seed = 0 if args.seed is None else args.seed
    rng = np.random.default_rng(seed)
    provenance: dict[str, object]
    if args.from_world is not None:
        count = 5 if args.demos_count is None else args.demos_count
        noise = 0.01 if args.noise is None else args.noise
        world = load_world(args.from_world)
        print(f"{world.name}: planning, then {count} demonstrations of its path", file=sys.stderr)
        demos = demos_from_world(world, count, noise, rng, time_limit=args.time, seed=args.seed)
        provenance = {"from_world": str(args.from_world), "demos_count": count, "noise_m": noise}
        if args.save_demos is not None:
            try:
                args.save_demos.parent.mkdir(parents=True, exist_ok=True)
                written = save_demonstrations(args.save_demos, demos)
            except (DemonstrationError, OSError) as exc:
                print(f"cannot write the demonstrations: {exc}", file=sys.stderr)
                return EXIT_INVALID_INPUT
            print(f"  wrote {written}")
            provenance["saved_demos"] = str(written)
        what = f"the demonstrations of {args.from_world}"
    else:
        demos = load_demonstrations(args.demos)
        provenance = {"demos": [str(p) for p in args.demos]}
        what = ", ".join(str(p) for p in args.demos)
    importlib.import_module("hocil_learn.dmp")  # imported before the fit is timed

    start = time.perf_counter()
    try:
        model = fit_model(
            args.kind, demos, rng, n_components=args.components, n_kernels=args.kernels
        )
    except UnstableModelError as exc:
        print(f"cannot fit {args.kind} to {what}: {exc}", file=sys.stderr)
        return EXIT_INVALID_INPUT
    except ValueError as exc:  # DemonstrationError included
        print(f"cannot fit {args.kind} to {what}: {exc}", file=sys.stderr)
        return EXIT_INVALID_INPUT
    fit_time = time.perf_counter() - start
    summary = fit_summary(model, demos, fit_time)
    try:
        path = save_model(model, args.out, metadata={**provenance, "seed": seed, **summary})
    except ModelFileError as exc:
        print(f"cannot save the model: {exc}", file=sys.stderr)
        return EXIT_INVALID_INPUT

    def per_demo(key: str) -> str:
        return ", ".join(f"{1e3 * e:.2f}" for e in summary[key])

    print(
        f"{args.kind}: fitted to {summary['n_demonstrations']} demonstration(s) "
        f"({summary['n_dims']}-D, {summary['n_samples']} samples) in {fit_time:.3f} s"
    )
    print(
        f"  reproduction RMS {1e3 * summary['reproduction_rms_m']:.2f} mm at the "
        f"demonstrations' times (per demonstration: {per_demo('reproduction_rms_per_demo_m')} mm)"
    )
    print(
        f"  path RMS {1e3 * summary['path_rms_m']:.2f} mm to the nearest reproduced point "
        f"(per demonstration: {per_demo('path_rms_per_demo_m')} mm)"
    )
    if "stability" in summary:
        verdict = "holds" if summary["eq_4_40_holds"] else "does not hold"
        note = "" if args.kind == "stable-ds" else " (not required of gmr-ds)"
        print(f"  Eq. (4.40) {verdict}{note}: {summary['stability']}")
    print(f"  wrote {path} ({FORMAT} v{VERSION})")
    return EXIT_OK
