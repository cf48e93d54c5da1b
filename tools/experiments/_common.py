"""What every experiment script shares: its command line, its output folder, its report.

Each script writes its figures and ``metrics.json`` into ``--out`` and prints
the metrics and the command that reproduces them.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from hocil.io import dumps_json, write_json


def experiment_parser(doc: str, out: str) -> argparse.ArgumentParser:
    """A parser with the options of every experiment: ``--out`` (default ``out``) and ``--seed``."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", default=out)
    parser.add_argument("--seed", type=int, default=0)
    return parser


def output_folder(args: argparse.Namespace) -> Path:
    """``args.out``, created."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def save_figure(fig: Any, path: Path, title: str | None = None) -> None:
    """Title (optional), lay out, write (120 dpi) and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def finish(script: str, args: argparse.Namespace, metrics: dict[str, Any]) -> None:
    """Write ``metrics.json`` into ``args.out``, print it and the command that reproduces it."""
    write_json(Path(args.out) / "metrics.json", metrics)
    print(dumps_json(metrics), end="")
    print(f"reproduce: python tools/experiments/{script} --out {args.out} --seed {args.seed}")


def path_length(x: np.ndarray) -> float:
    """Length of a polyline ``x`` (K, d), m."""
    return float(np.linalg.norm(np.diff(x, axis=0), axis=1).sum())
