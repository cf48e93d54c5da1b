"""Malformed demonstration and model files: a clear hocil error, never a traceback (issue 13)."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hocil_learn.demos as demos_module
import hocil_learn.npz as npz_module
from hocil.errors import DemonstrationError, ModelFileError
from hocil_learn.demos import load_demonstrations
from hocil_learn.io import load_model

MODELS = Path(__file__).resolve().parent / "data" / "models"


def _error(kind: type[Exception], load: Callable[[Path], Any], path: Path, words: str) -> str:
    with pytest.raises(kind) as info:
        load(path)
    message = str(info.value)
    assert str(path) in message, message
    assert words in message, (words, message)
    assert "np.float64" not in message and "Traceback" not in message
    return message


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=True)
    return buf.getvalue()


def _zip(path: Path, members: dict[str, bytes], compress: bool = False) -> Path:
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", compression=method) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _huge_header() -> bytes:
    buf = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue()  # the magic and the header, no data


# ----------------------------------------------------------------------- CSV
_BAD_CSV: list[tuple[str | bytes, str]] = [
    (b"t,x\n0,1\n1,\xe9\n", "not UTF-8"),
    (b"t,x\n0,1\x00\n", "binary"),
    (b"\x89PNG\r\n\x1a\n", "PNG"),
    ("", "empty file"),
    ("t,x\n0,1\n1,inf\n", "line 3, column 'x': 'inf' is NaN or infinite"),
    ("t,x\n0,1\n-NaN,2\n", "line 3, column 't': '-NaN' is NaN or infinite"),
    ("t,x\n0,1\n1,1_000\n", "line 3, column 'x': '1_000' is not a plain decimal"),
    ("t,x\n0,1\n1,0x10\n", "'0x10' is not a number"),
    ("t,x\n0,1\n1,1e400\n", "line 3, column 'x': 1e400 is outside"),
    ("t,x\n0,1\n1,20000\n", "line 3, column 'x': 20000 is outside [-10000, 10000]"),
    ("t,x\n0,1\n1e7,2\n", "line 3, column 't': 1e7 is outside"),
    ("t,x\n0,1\n20000,2\n", "lasts 20000 s"),
    ("t,,x\n0,1,2\n1,2,3\n", "column 2 of the header has no name"),
    ('t,x\n0,1\n1,"2\n', "not valid CSV"),
    ("t,x\n0," + "1" * 200_000 + "\n", "not valid CSV"),
    ("t," + ",".join(f"c{i}" for i in range(101)) + "\n", "101 position columns"),
    ("t,x,x\n0,1,2\n", "repeated column names"),
]


@pytest.mark.parametrize(
    ("content", "words"),
    [pytest.param(c, w, id=f"{i:02d}-{w[:30]}") for i, (c, w) in enumerate(_BAD_CSV)],
)
def test_malformed_csv_demonstrations(tmp_path: Path, content: str | bytes, words: str) -> None:
    path = tmp_path / "demo.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    _error(DemonstrationError, load_demonstrations, path, words)


@pytest.mark.parametrize("kind", ["directory", "long name", "missing"])
def test_unreadable_demonstration_paths(tmp_path: Path, kind: str) -> None:
    path = {
        "directory": tmp_path / "folder.csv",
        "long name": tmp_path / ("d" * 300 + ".csv"),
        "missing": tmp_path / "nowhere.csv",
    }[kind]
    if kind == "directory":
        path.mkdir()
    words = {"directory": "directory", "long name": "cannot read", "missing": "no such file"}
    _error(DemonstrationError, load_demonstrations, path, words[kind])
    npz = path.with_suffix(".npz")
    if kind == "directory":
        npz.mkdir()
    _error(DemonstrationError, load_demonstrations, npz, words[kind])


def test_csv_sizes_are_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(demos_module, "MAX_SAMPLES", 5)
    monkeypatch.setattr(demos_module, "MAX_DEMOS", 2)
    path = tmp_path / "demo.csv"
    path.write_text("t,x\n" + "".join(f"{i},0\n" for i in range(10)))
    _error(DemonstrationError, load_demonstrations, path, "more than 5 samples")
    path.write_text("demo,t,x\na,0,0\nb,0,0\nc,0,0\n")
    _error(DemonstrationError, load_demonstrations, path, "line 4: more than 2 demonstrations")


# ----------------------------------------------------------------------- NPZ
def _bad_npz(tmp_path: Path, kind: str) -> tuple[Path, str]:
    path = tmp_path / "demo.npz"
    t, x = np.linspace(0.0, 1.0, 4), np.zeros((4, 2))
    if kind == "garbage":
        path.write_bytes(b"PK\x03\x04" + bytes(range(256)) * 4)
        return path, "not an .npz (zip) archive"
    if kind == "truncated":
        np.savez(path, t=t, x=x)
        path.write_bytes(path.read_bytes()[:-30])
        return path, "not an .npz (zip) archive"
    if kind == "bad CRC":
        np.savez(path, t=t, x=x)
        data = bytearray(path.read_bytes())
        data[100] ^= 0xFF  # inside the first member's data
        path.write_bytes(bytes(data))
        return path, "corrupted archive"
    if kind == "pickle":
        _zip(path, {"t.npy": _npy(t), "x.npy": _npy(np.array([{"a": 1}], dtype=object))})
        return path, "array 'x' has dtype object"
    if kind == "huge header":
        _zip(path, {"t.npy": _huge_header(), "x.npy": _npy(x)})
        return path, "claims 8000000000000 bytes"
    if kind == "not npy":
        _zip(path, {"t.npy": _npy(t), "notes.txt": b"hello"})
        return path, "member 'notes.txt' is not a .npy array"
    if kind == "nan":
        x[1, 0] = np.nan
        np.savez(path, t=t, x=x)
        return path, "array 'x', sample 1, column 0: nan is not finite"
    if kind == "too large":
        x[2, 1] = 1e9
        np.savez(path, t=t, x=x)
        return path, "sample 2, column 1: 1000000000.0 is outside [-10000, 10000]"
    if kind == "text":
        np.savez(path, t=np.array(["0", "1"]), x=np.zeros((2, 1)))
        return path, "array 't' has dtype <U1, not numbers"
    if kind == "complex":
        np.savez(path, t=t, x=x.astype(complex))
        return path, "array 'x' has dtype complex128"
    if kind == "3-D":
        np.savez(path, t=t, x=np.zeros((4, 2, 2)))
        return path, "array 'x' has shape (4, 2, 2)"
    if kind == "long":
        np.savez(path, t=np.array([0.0, 2.0e4]), x=np.zeros((2, 1)))
        return path, "lasts 20000 s"
    raise AssertionError(kind)


_NPZ_CASES = [
    "garbage",
    "truncated",
    "bad CRC",
    "pickle",
    "huge header",
    "not npy",
    "nan",
    "too large",
    "text",
    "complex",
    "3-D",
    "long",
]


@pytest.mark.parametrize("kind", _NPZ_CASES)
def test_malformed_npz_demonstrations(tmp_path: Path, kind: str) -> None:
    path, words = _bad_npz(tmp_path, kind)
    _error(DemonstrationError, load_demonstrations, path, words)


def test_a_zip_bomb_is_refused_before_it_is_inflated(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(npz_module, "MAX_NPZ_BYTES", 1_000_000)
    path = _zip(tmp_path / "bomb.npz", {"t.npy": _npy(np.zeros(1_000_000))}, compress=True)
    assert path.stat().st_size < 100_000
    _error(DemonstrationError, load_demonstrations, path, "zip bomb")
    _error(ModelFileError, load_model, path, "zip bomb")


# ----------------------------------------------------------------------- model files
def _model_with_header(tmp_path: Path, edit: Callable[[str], str]) -> Path:
    with np.load(MODELS / "dmp.npz", allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["header"] = np.array(edit(str(arrays["header"][()])))
    path = tmp_path / "model.npz"
    np.savez(path, **arrays)
    return path


def _set(section: str, key: str, value: Any) -> Callable[[str], str]:
    def edit(text: str) -> str:
        header = json.loads(text)
        header[section][key] = value
        return json.dumps(header)

    return edit


_BAD_HEADERS: dict[str, tuple[Callable[[str], str], str]] = {
    "NaN": (lambda h: h.replace('"tau": 2.2', '"tau": NaN'), "NaN is not a finite number"),
    "Infinity": (
        lambda h: h.replace('"tau": 2.2', '"tau": -Infinity'),
        "-Infinity is not a finite number",
    ),
    "deep": (lambda h: "[" * 100_000 + "]" * 100_000, "not valid JSON"),
    "long integer": (lambda h: h.replace('"tau": 2.2', '"tau": ' + "9" * 5000), "not valid JSON"),
    "tau too long": (_set("configuration", "tau", 1.0e9), "'configuration.tau' must be in"),
    "tau_ negative": (_set("attributes", "tau_", -1.0), "'attributes.tau_' must be in"),
    "huge n_dims_": (_set("attributes", "n_dims_", 10**30), "array 'weights_' has shape (3, 12)"),
    "text n_basis": (_set("hyperparameters", "n_basis", "many"), "'hyperparameters.n_basis'"),
    "41-digit integer": (
        lambda h: h.replace('"tau": 2.2', '"tau": ' + "9" * 41),
        "an integer of 41 digits",
    ),
    "float beyond range": (
        lambda h: h.replace('"tau": 2.2', '"tau": 1e400'),
        "beyond the floating-point range",
    ),
}


@pytest.mark.parametrize("case", list(_BAD_HEADERS))
def test_malformed_model_headers(tmp_path: Path, case: str) -> None:
    edit, words = _BAD_HEADERS[case]
    path = _model_with_header(tmp_path, edit)
    _error(ModelFileError, load_model, path, words)


@pytest.mark.parametrize(
    "kind", ["garbage", "truncated", "bad CRC", "pickle", "huge header", "not npy"]
)
def test_corrupt_model_archives(tmp_path: Path, kind: str) -> None:
    path, words = _bad_npz(tmp_path, kind)
    _error(ModelFileError, load_model, path, words)


@pytest.mark.parametrize("kind", ["directory", "long name"])
def test_unreadable_model_paths(tmp_path: Path, kind: str) -> None:
    path = tmp_path / ("model.npz" if kind == "directory" else "m" * 300 + ".npz")
    if kind == "directory":
        path.mkdir()
    words = "directory" if kind == "directory" else "cannot read"
    _error(ModelFileError, load_model, path, words)


def test_the_bundled_model_files_still_load() -> None:
    for path in sorted(MODELS.glob("*.npz")):
        if path.stem != "rollouts":
            load_model(path)


def test_header_kind_must_match_the_arrays(tmp_path: Path) -> None:
    """A header whose ``kind`` disagrees with its arrays is refused, not silently re-labelled."""
    from hocil_learn.demos import Demonstration
    from hocil_learn.dmp import DMP
    from hocil_learn.io import save_model

    t = np.linspace(0.0, 1.0, 50)
    model = DMP().fit(Demonstration(t, np.column_stack([t, t**2])))
    good = save_model(model, tmp_path / "dmp.npz")
    arrays = dict(np.load(good, allow_pickle=False))
    header = json.loads(str(arrays["header"][()]))
    assert header["kind"] == "dmp"
    header["kind"] = "stable-ds"
    arrays["header"] = np.array(json.dumps(header))
    bad = tmp_path / "relabelled.npz"
    np.savez(bad, **arrays)
    with pytest.raises(ModelFileError, match="header kind 'stable-ds' does not match"):
        load_model(bad)


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda h: h["hyperparameters"].update(optimizer=3.5), "must be a string"),
        (lambda h: h["hyperparameters"].update(stable="yes"), "must be true or false"),
        (lambda h: h["attributes"]["fit_info"].update(mse_initial=-1.0), "must be in [0"),
        (lambda h: h["attributes"]["fit_info"].update(n_iter=-1), "'attributes.fit_info.n_iter'"),
        (lambda h: h["attributes"].update(fit_info=[1, 2]), "must be a JSON object"),
    ],
)
def test_ds_header_entries_are_typed(
    tmp_path: Path, edit: Callable[[dict[str, Any]], None], words: str
) -> None:
    with np.load(MODELS / "stable-ds.npz", allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    header = json.loads(str(arrays["header"][()]))
    edit(header)
    arrays["header"] = np.array(json.dumps(header))
    path = tmp_path / "model.npz"
    np.savez(path, **arrays)
    _error(ModelFileError, load_model, path, words)
