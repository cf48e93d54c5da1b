"""The results journal: completed runs written atomically, one line each, as they finish.

``OUT/runs.jsonl`` holds one JSON object per completed run, appended with a
single ``write`` and made durable with ``fsync`` before the next run is
recorded. A kill can therefore only leave a torn *last* line (a run that was
not recorded); :meth:`Journal.open` drops it and truncates the file to the
last complete line, so ``--resume`` redoes exactly the runs that are missing
and never records a run twice (:meth:`Journal.append` refuses a key it has).

``OUT/manifest.json`` (written atomically, :func:`hocil.io.write_json`)
holds the settings that change results; resuming with different ones is an
error, because the new runs would not be comparable with the old.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hocil.errors import BenchConfigError
from hocil.io import to_jsonable, write_json

JOURNAL = "runs.jsonl"
MANIFEST = "manifest.json"

RunKey = tuple[str, str, int]


def key_of(record: Mapping[str, Any]) -> RunKey:
    """The key (problem, planner, run index) of a run record."""
    return (str(record["problem"]), str(record["planner"]), int(record["run"]))


class Journal:
    """Append-only store of run records in ``folder``.

    Parameters
    ----------
    folder : Path
        The benchmark's output folder.
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / JOURNAL
        self.manifest_path = self.folder / MANIFEST
        self.records: dict[RunKey, dict[str, Any]] = {}
        self._fd: int | None = None

    def open(self, settings: Mapping[str, Any], resume: bool, meta: Mapping[str, Any]) -> None:
        """Open for appending, loading completed runs when resuming.

        Parameters
        ----------
        settings : mapping
            Result-affecting settings; must equal those of a resumed benchmark.
        resume : bool
            Continue the benchmark in the folder. Without it a folder that
            already holds runs is refused.
        meta : mapping
            Extra manifest content (dates, versions); not compared.

        Raises
        ------
        BenchConfigError
            If the folder holds runs and ``resume`` is false, or the settings differ.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        settings = to_jsonable(settings)
        if self.path.exists() and self.path.stat().st_size > 0 and not resume:
            raise BenchConfigError(
                f"{self.folder} already holds benchmark runs ({self.path.name}); "
                "pass --resume to continue it, or choose another --out"
            )
        if resume and self.manifest_path.exists():
            old = json.loads(self.manifest_path.read_text())
            differ = [
                f"{k}: {old['settings'].get(k)!r} there, {settings.get(k)!r} now"
                for k in sorted(set(settings) | set(old.get("settings", {})))
                if old["settings"].get(k) != settings.get(k)
            ]
            if differ:
                raise BenchConfigError(
                    f"cannot resume {self.folder}: settings differ ({'; '.join(differ)})"
                )
            manifest = {**old, "resumed": [*old.get("resumed", []), meta.get("started")]}
        else:
            manifest = {"format": 1, "settings": settings, **meta}
        write_json(self.manifest_path, manifest, indent=1)
        self.manifest = manifest
        if resume and self.path.exists():
            self.records = self._load()
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)

    def _load(self) -> dict[RunKey, dict[str, Any]]:
        data = self.path.read_bytes()
        end = data.rfind(b"\n") + 1
        if end < len(data):
            # A torn last line: the run it held was never recorded; drop it.
            with open(self.path, "r+b") as fh:
                fh.truncate(end)
                fh.flush()
                os.fsync(fh.fileno())
        records: dict[RunKey, dict[str, Any]] = {}
        for number, line in enumerate(data[:end].splitlines(), start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError as exc:
                raise BenchConfigError(f"{self.path}:{number}: corrupt record ({exc})") from exc
            # The first record of a key wins; append() never writes a second one.
            records.setdefault(key_of(record), record)
        return records

    def append(self, record: Mapping[str, Any]) -> None:
        """Record one completed run durably (one ``write`` + ``fsync``)."""
        if self._fd is None:
            raise BenchConfigError("journal is not open")
        key = key_of(record)
        if key in self.records:
            raise BenchConfigError(f"run {key} is already recorded")
        line = (json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n").encode()
        written = os.write(self._fd, line)
        if written != len(line):
            raise OSError(f"short write to {self.path}: {written} of {len(line)} bytes")
        os.fsync(self._fd)
        self.records[key] = dict(record)

    def close(self) -> None:
        """Close the journal file."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
