"""Mesh files (STL, OBJ) of obstacles, loaded once and checked when the world is loaded.

A mesh that passes :func:`load_mesh` is a triangle soup that every later
stage can use: coal's BVH (:mod:`hocil_plan.collision`), MuJoCo's mesh asset
(:mod:`hocil_control.mjcf`) and the base footprint (:mod:`hocil.world`).
Everything else is refused with a :class:`~hocil.errors.WorldFileError` that
names the world file, the field and the mesh file: an unreadable or binary
garbage file, a file with no triangles, non-finite or out-of-range vertices,
face indices outside the vertex list, degenerate index rows, and meshes
beyond :data:`MAX_TRIANGLES` or :data:`MAX_MESH_BYTES`.

Loaded meshes are cached by path, size and modification time, so the
checker, the MJCF generator and the footprint read each file once.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hocil.errors import WorldFileError

#: Largest mesh file read, bytes.
MAX_MESH_BYTES = 256 * 1024 * 1024
#: Most triangles of one mesh (coal's BVH build is ~1 s per million).
MAX_TRIANGLES = 2_000_000
#: Largest vertex coordinate once scaled, m (a world is at most kilometres wide).
MAX_COORDINATE = 1e4
#: Mesh formats read.
MESH_SUFFIXES = (".stl", ".obj")


@dataclass(frozen=True)
class Mesh:
    """A checked triangle mesh, in the mesh file's frame and units (before scaling).

    Attributes
    ----------
    vertices : ndarray, shape (V, 3)
        Vertex positions, float64, finite.
    faces : ndarray, shape (F, 3)
        Vertex indices of each triangle, int64, all in ``[0, V)``, F >= 1.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def scaled(self, scale: np.ndarray) -> np.ndarray:
        """Vertices multiplied by per-axis ``scale`` (shape (3,)), shape (V, 3)."""
        return np.asarray(self.vertices * np.asarray(scale, dtype=float))


def load_mesh(
    path: str | Path,
    scale: np.ndarray | None = None,
    *,
    file: str = "",
    field: str = "",
    error: type[WorldFileError] = WorldFileError,
) -> Mesh:
    """Load a mesh file and check that it is a usable triangle mesh.

    Parameters
    ----------
    path : str or Path
        The STL or OBJ file.
    scale : ndarray, shape (3,), optional
        The scale the world applies; scaled vertices must stay within
        :data:`MAX_COORDINATE`.
    file, field : str
        The world file and the field that names the mesh (for messages);
        ``file`` defaults to the mesh path.
    error : type
        The file format's exception.

    Raises
    ------
    WorldFileError
        Of type ``error``, naming ``file``, ``field`` and the mesh.
    """
    p = Path(path)
    where = file or str(p)

    def fail(reason: str) -> WorldFileError:
        return error(where, field, f"mesh {p}: {reason}")

    try:
        if p.is_dir():
            raise fail("is a directory, not a mesh file")
        if not p.is_file():
            raise fail("file not found")
        stat = p.stat()
    except OSError as exc:
        raise fail(f"cannot read the file: {exc.strerror or exc}") from None
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise fail(f"unsupported format {p.suffix!r}; use {' or '.join(MESH_SUFFIXES)}")
    if stat.st_size == 0:
        raise fail("the file is empty")
    if stat.st_size > MAX_MESH_BYTES:
        raise fail(f"is {stat.st_size} bytes; meshes are read up to {MAX_MESH_BYTES}")
    vertices, faces = _read(str(p.resolve()), stat.st_size, stat.st_mtime_ns, fail)
    if scale is not None:
        extent = float(np.abs(vertices).max(initial=0.0)) * float(np.abs(scale).max())
        if not extent <= MAX_COORDINATE:
            raise fail(
                f"scaled vertices reach {extent:g} m; at most {MAX_COORDINATE:g} m from the "
                "mesh origin"
            )
    return Mesh(vertices, faces)


# A face token that is exactly 0 (OBJ indices start at 1; trimesh would silently wrap it).
_OBJ_ZERO_INDEX = re.compile(rb"^f[ \t]+(?:[^\n]*?[ \t])?0(?=[/ \t\r\n]|$)", re.MULTILINE)


def _check_obj_indices(resolved: str) -> None:
    data = Path(resolved).read_bytes()
    match = _OBJ_ZERO_INDEX.search(data)
    if match is not None:
        line = data.count(b"\n", 0, match.start()) + 1
        raise _MeshProblem(f"face index 0 on line {line}; OBJ vertex indices start at 1")


def _read(resolved: str, size: int, mtime_ns: int, fail: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        return _read_cached(resolved, size, mtime_ns)
    except _MeshProblem as exc:
        raise fail(str(exc)) from None


class _MeshProblem(Exception):
    """Why a mesh file is unusable (turned into the caller's error with its location)."""


@functools.lru_cache(maxsize=64)
def _read_cached(resolved: str, size: int, mtime_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Parse and check; ``size`` and ``mtime_ns`` key the cache so an edited file is re-read."""
    import trimesh

    if resolved.lower().endswith(".obj"):
        _check_obj_indices(resolved)
    try:
        loaded: Any = trimesh.load(resolved, force="mesh", process=False)
    except Exception as exc:  # trimesh's parsers raise any type (even ModuleNotFoundError)
        raise _MeshProblem(
            f"cannot be read as {Path(resolved).suffix.lstrip('.').upper()}: "
            f"{type(exc).__name__}: {str(exc)[:200]}"
        ) from None
    try:
        vertices = np.asarray(loaded.vertices, dtype=np.float64).reshape(-1, 3)
        faces_raw = np.asarray(loaded.faces)
    except (AttributeError, ValueError, TypeError) as exc:
        raise _MeshProblem(f"has no triangle data ({type(exc).__name__})") from None
    if faces_raw.size == 0:
        raise _MeshProblem("has no triangles")
    if faces_raw.ndim != 2 or faces_raw.shape[1] != 3:
        raise _MeshProblem(f"faces have shape {faces_raw.shape}; expected (F, 3) triangles")
    if len(faces_raw) > MAX_TRIANGLES:
        raise _MeshProblem(f"has {len(faces_raw)} triangles; at most {MAX_TRIANGLES}")
    if len(vertices) < 3:
        raise _MeshProblem(f"has {len(vertices)} vertices; a triangle needs 3")
    if not np.isfinite(vertices).all():
        row = int(np.flatnonzero(~np.isfinite(vertices).all(axis=1))[0])
        raise _MeshProblem(f"vertex {row} is not finite: {vertices[row].tolist()}")
    extent = float(np.abs(vertices).max())
    if extent > MAX_COORDINATE:
        raise _MeshProblem(f"a vertex lies {extent:g} from the origin; at most {MAX_COORDINATE:g}")
    if not np.issubdtype(faces_raw.dtype, np.integer):
        raise _MeshProblem(f"face indices are not integers ({faces_raw.dtype})")
    faces = faces_raw.astype(np.int64)
    low, high = int(faces.min()), int(faces.max())
    if low < 0 or high >= len(vertices):
        bad = low if low < 0 else high
        raise _MeshProblem(f"face index {bad} is outside the {len(vertices)} vertices")
    edges = vertices[faces[:, 1:]] - vertices[faces[:, :1]]
    areas = np.linalg.norm(np.cross(edges[:, 0], edges[:, 1]), axis=1)
    if not float(areas.max()) > 0.0 or not math.isfinite(float(areas.sum())):
        raise _MeshProblem("every triangle is degenerate (zero area)")
    # The checked soup, merged as trimesh's default loading does (so the BVH is unchanged).
    merged = trimesh.Trimesh(vertices, faces, process=True)
    vertices = np.asarray(merged.vertices, dtype=np.float64)
    faces = np.asarray(merged.faces, dtype=np.int64)
    if len(faces) == 0:
        raise _MeshProblem("has no triangles once degenerate ones are removed")
    vertices.setflags(write=False)
    faces.setflags(write=False)
    return vertices, faces
