"""``python -m hocil_plan.bench ...``: ``hocil bench`` without the ``hocil`` entry point."""

from __future__ import annotations

import os
import sys

from hocil_plan.bench.cli import run

if __name__ == "__main__":
    code = run()
    sys.stdout.flush()
    sys.stderr.flush()
    # Skip interpreter teardown: nanobind's harmless leak reports (NOTES.md).
    os._exit(code)
