"""The one validating path of every user-supplied text file, and the strict field reader.

Every file a user hands to hocil is read here: world files
(:mod:`hocil.world`), scenario files (:mod:`hocil.scenarios`), MoveIt scenes,
requests and ``robot.yaml`` (:mod:`hocil_plan.bench.moveit`), URDF and SRDF
(:mod:`hocil.robot`), CSV demonstrations (:mod:`hocil_learn.demos`).

:func:`read_text`
    decodes the bytes strictly as UTF-8 (a UTF-8 byte-order mark is
    allowed), refusing directories, unreadable paths, binary files (a NUL
    byte, a PNG/ELF/gzip header, UTF-16 or UTF-32 text) and files larger
    than :data:`MAX_TEXT_BYTES`, with the byte offset and line of a bad byte.
:func:`read_yaml`
    parses YAML with libyaml's C loader when available, after a streaming
    pass over the parser's events (no recursion, so no deep-nesting crash)
    that bounds the nesting depth (:data:`MAX_DEPTH`), the number of aliases
    (:data:`MAX_ALIASES`) and the size of the document with every alias
    expanded (:data:`MAX_NODES`: a "billion laughs" is refused before it is
    built). Duplicate mapping keys are errors (YAML's "last one wins" would
    silently drop a setting), and integers longer than :data:`MAX_INT_DIGITS`
    digits are refused before Python converts them.
:class:`FieldReader`
    reads the parsed data field by field with dotted paths
    (``obstacles[2].size``); every error names the file, the field and the
    value, in plain numbers, and numbers can be bounded to the range every
    later stage can afford.

Every error is the file format's :class:`~hocil.errors.WorldFileError`
subclass, so the command line reports it with exit code 3.
"""

from __future__ import annotations

import codecs
import contextlib
import gc
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hocil.errors import WorldFileError

#: Largest text file read, bytes (a 100,000-obstacle world is about 10 MB).
MAX_TEXT_BYTES = 256 * 1024 * 1024
#: Deepest nesting of YAML collections (world files need 5).
MAX_DEPTH = 64
#: Most aliases (``*name``) in one YAML document.
MAX_ALIASES = 10_000
#: Most nodes of a YAML document once every alias is expanded.
MAX_NODES = 20_000_000
#: Longest integer literal, digits (a physical quantity has far fewer).
MAX_INT_DIGITS = 40

_BINARY_SIGNATURES: dict[bytes, str] = {
    b"\x89PNG": "a PNG image",
    b"\x7fELF": "an ELF executable",
    b"\x1f\x8b": "gzip-compressed data",
    b"PK\x03\x04": "a ZIP archive",
    b"%PDF": "a PDF document",
    codecs.BOM_UTF32_LE: "UTF-32 text",
    codecs.BOM_UTF32_BE: "UTF-32 text",
    codecs.BOM_UTF16_LE: "UTF-16 text",
    codecs.BOM_UTF16_BE: "UTF-16 text",
}

_BaseLoader: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_INT_DIGITS = re.compile(r"[0-9a-fA-F]")


def plain(value: Any, limit: int = 80) -> str:
    """``value`` for a message: numpy types as plain numbers, long values shortened."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    elif isinstance(value, (list, tuple)):
        value = [v.item() if isinstance(v, np.generic) else v for v in value]
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 5] + " ...]"


# --------------------------------------------------------------------------- text
def read_text(path: str | Path, error: type[WorldFileError] = WorldFileError) -> str:
    """The text of a user-supplied file, decoded strictly as UTF-8.

    Parameters
    ----------
    path : str or Path
        The file.
    error : type
        The file format's exception (:class:`WorldFileError` or a subclass).

    Raises
    ------
    WorldFileError
        Of type ``error``: the path is missing, a directory, unreadable or too
        long for the file system; the file is larger than
        :data:`MAX_TEXT_BYTES`, binary, or not UTF-8 (the message gives the
        offending byte, its offset and line).
    """
    p = Path(path)
    where = str(p)
    try:
        if p.is_dir():
            raise error(where, "", "is a directory, not a file")
        if not p.is_file():
            raise error(where, "", "file not found")
        size = p.stat().st_size
        if size > MAX_TEXT_BYTES:
            raise error(where, "", f"is {size} bytes; text files are read up to {MAX_TEXT_BYTES}")
        data = p.read_bytes()
    except OSError as exc:
        raise error(where, "", f"cannot read the file: {exc.strerror or exc}") from None
    for signature, kind in _BINARY_SIGNATURES.items():
        if data.startswith(signature):
            raise error(where, "", f"is {kind}, not UTF-8 text")
    if data.startswith(codecs.BOM_UTF8):
        data = data[len(codecs.BOM_UTF8) :]
    nul = data.find(b"\x00")
    if nul >= 0:
        raise error(where, "", f"is binary, not text (a NUL byte at offset {nul})")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        byte = data[exc.start]
        raise error(
            where,
            "",
            f"is not UTF-8 text: byte 0x{byte:02x} at offset {exc.start} (line {line}); "
            "save the file as UTF-8",
        ) from None


# --------------------------------------------------------------------------- YAML
class _StrictLoader(_BaseLoader):  # type: ignore[misc, valid-type]
    """The safe loader, refusing duplicate keys and over-long integers."""

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        # A tag can force any text through a constructor (``!!float abc``, an
        # impossible ``!!timestamp``); their Python errors become YAML errors with the line.
        try:
            return super().construct_object(node, deep=deep)
        except (ValueError, TypeError, AttributeError, OverflowError, IndexError) as exc:
            if isinstance(exc, yaml.YAMLError):
                raise
            text = node.value if isinstance(node, yaml.ScalarNode) else node.tag
            kind = node.tag.rsplit(":", 1)[-1]
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {plain(text)} as {kind}: {exc}", node.start_mark
            ) from None


def _construct_mapping(loader: Any, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: dict[Any, yaml.Node] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "a mapping key must be a plain value", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                f"key {plain(key)} is given twice",
                seen[key].start_mark,
                "found again",
                key_node.start_mark,
            )
        seen[key] = key_node
    return dict(yaml.constructor.SafeConstructor.construct_mapping(loader, node, deep=deep))


def _construct_int(loader: Any, node: yaml.ScalarNode) -> int:
    digits = len(_INT_DIGITS.findall(str(node.value)))
    if digits > MAX_INT_DIGITS:
        raise yaml.constructor.ConstructorError(
            None,
            None,
            f"an integer of {digits} digits is out of range (at most {MAX_INT_DIGITS})",
            node.start_mark,
        )
    return int(yaml.constructor.SafeConstructor.construct_yaml_int(loader, node))


# YAML 1.2 floats (1e5, 1E-3, 2e+8) that YAML 1.1 reads as text: numbers, as a user means them.
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?([0-9][0-9_]*(\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)
_StrictLoader.add_constructor("tag:yaml.org,2002:map", _construct_mapping)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)


def _where(mark: Any) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""


def _check_events(text: str, file: str, error: type[WorldFileError]) -> None:
    """Bound depth, aliases and expanded size in one pass over the parser's events."""
    depth = 0
    aliases = 0
    sizes: dict[str, int] = {}  # anchor -> expanded node count
    stack: list[list[Any]] = [[0, None]]  # [node count, anchor] per open collection
    for event in yaml.parse(text, Loader=_BaseLoader):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise error(
                    file,
                    "",
                    f"{_where(event.start_mark)}: nested {depth} levels deep (at most {MAX_DEPTH})",
                )
            stack.append([1, event.anchor])
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
            count, anchor = stack.pop()
            if anchor is not None:
                sizes[anchor] = count
            stack[-1][0] += count
        elif isinstance(event, yaml.ScalarEvent):
            stack[-1][0] += 1
            if event.anchor is not None:
                sizes[event.anchor] = 1
        elif isinstance(event, yaml.AliasEvent):
            aliases += 1
            if aliases > MAX_ALIASES:
                raise error(
                    file, "", f"{_where(event.start_mark)}: more than {MAX_ALIASES} aliases"
                )
            if any(entry[1] == event.anchor for entry in stack):
                raise error(
                    file,
                    "",
                    f"{_where(event.start_mark)}: alias *{event.anchor} refers to a collection "
                    "that contains it (a recursive structure)",
                )
            stack[-1][0] += sizes.get(event.anchor or "", 1)
        else:
            continue
        if stack[-1][0] > MAX_NODES:
            raise error(
                file,
                "",
                f"{_where(event.start_mark)}: the document expands to more than {MAX_NODES} "
                "values (an alias bomb?)",
            )


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause Python's cyclic garbage collector for the ``with`` block.

    Building a large document allocates millions of containers, none of them
    garbage, and every full collection traverses all of them: pausing it
    took ``load_world`` of a 100,000-obstacle world file from 29 s to 17 s.
    Reference counting still frees everything as usual.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def parse_yaml(text: str, file: str, error: type[WorldFileError] = WorldFileError) -> Any:
    """Parse YAML text (see the module docstring for the bounds); errors give the line."""
    try:
        with paused_gc():
            _check_events(text, file, error)
            return yaml.load(text, Loader=_StrictLoader)  # CSafeLoader or SafeLoader underneath
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f"{_where(mark)}: " if mark is not None else ""
        context = getattr(exc, "context", None)
        context_mark = getattr(exc, "context_mark", None)
        if context and context_mark is not None and "twice" in context:
            where = f"{_where(mark)}: "
            problem = f"{context} (first at {_where(context_mark)})"
        raise error(file, "", f"not valid YAML: {where}{problem}") from None
    except RecursionError:  # a structure the event pass bounded cannot recurse this deep
        raise error(file, "", "not valid YAML: nested too deeply") from None


def read_yaml(path: str | Path, error: type[WorldFileError] = WorldFileError) -> Any:
    """Read and parse a YAML file through :func:`read_text` and :func:`parse_yaml`.

    Returns
    -------
    object
        The parsed document.

    Raises
    ------
    WorldFileError
        Of type ``error``: anything :func:`read_text` refuses, an empty
        file, invalid YAML (with its line), duplicate keys, or a document
        beyond the bounds of the module docstring.
    """
    text = read_text(path, error)
    if not text.strip():
        raise error(str(path), "", "the file is empty")
    return parse_yaml(text, str(path), error)


def join(path: str, key: str) -> str:
    """The dotted path of ``key`` below ``path`` (``"" + "a"`` is ``"a"``)."""
    return f"{path}.{key}" if path else key


# --------------------------------------------------------------------------- fields
class FieldReader:
    """Field access with dotted paths, so that every error names the file and the field.

    Parameters
    ----------
    file : str or Path
        The file being read (for messages).
    error : type
        The file format's exception, :class:`WorldFileError` or a subclass
        (``SceneFileError`` for MoveIt scenes).
    """

    def __init__(self, file: str | Path, error: type[WorldFileError] = WorldFileError) -> None:
        self.file = str(file)
        self.error = error

    def fail(self, path: str, reason: str) -> WorldFileError:
        """The format's exception for field ``path`` (to be raised by the caller)."""
        return self.error(self.file, path, reason)

    def mapping(self, value: Any, path: str, allowed: Sequence[str]) -> Mapping[str, Any]:
        """``value`` as a mapping whose keys are all in ``allowed``."""
        if not isinstance(value, Mapping):
            raise self.fail(path, f"expected a mapping, got {describe(value)}")
        unknown = [k for k in value if k not in allowed]
        if unknown:
            raise self.fail(
                f"{path}.{unknown[0]}" if path else str(unknown[0]),
                f"unknown key; allowed keys: {', '.join(allowed)}",
            )
        return value

    def section(
        self, m: Mapping[str, Any], key: str, path: str, allowed: Sequence[str]
    ) -> Mapping[str, Any]:
        """The optional mapping ``m[key]``: empty when absent or null, an error if not a mapping."""
        value = m.get(key)
        if value is None:
            return {}
        return self.mapping(value, join(path, key), allowed)

    def require(self, m: Mapping[str, Any], key: str, path: str) -> Any:
        """``m[key]``, or an error naming the missing key."""
        if key not in m:
            raise self.fail(join(path, key), "missing required key")
        return m[key]

    def number(
        self,
        value: Any,
        path: str,
        positive: bool = False,
        nonneg: bool = False,
        low: float | None = None,
        high: float | None = None,
    ) -> float:
        """A finite number (optionally > 0, >= 0, and within ``[low, high]``); no booleans."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"expected a number, got {plain(value)}")
        try:
            v = float(value)
        except OverflowError:
            raise self.fail(path, f"is out of range: {str(value)[:20]}...") from None
        if not math.isfinite(v):
            raise self.fail(path, f"must be finite, got {plain(value)}")
        if positive and v <= 0:
            raise self.fail(path, f"must be positive, got {plain(value)}")
        if nonneg and v < 0:
            raise self.fail(path, f"must be non-negative, got {plain(value)}")
        if (low is not None and v < low) or (high is not None and v > high):
            lo = "-inf" if low is None else f"{low:g}"
            hi = "inf" if high is None else f"{high:g}"
            sign = ""
            if low is not None and low > 0 and v <= 0:
                sign = "must be positive: "
            elif low is not None and low == 0 and v < 0:
                sign = "must be non-negative: "
            raise self.fail(path, f"{sign}must be in [{lo}, {hi}], got {v:g}")
        return v

    def integer(
        self, value: Any, path: str, minimum: int | None = None, maximum: int | None = None
    ) -> int:
        """An integer within ``[minimum, maximum]``; booleans and floats are refused."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"expected an integer, got {plain(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(path, f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.fail(path, f"must be <= {maximum}, got {value}")
        return int(value)

    def vector(
        self,
        value: Any,
        path: str,
        length: int,
        positive: bool = False,
        low: float | None = None,
        high: float | None = None,
    ) -> np.ndarray:
        """A list of ``length`` finite numbers (each within ``[low, high]``), shape (length,)."""
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise self.fail(path, f"expected a list of {length} numbers, got {plain(value)}")
        return np.array(
            [
                self.number(v, f"{path}[{i}]", positive=positive, low=low, high=high)
                for i, v in enumerate(value)
            ]
        )

    def string(self, value: Any, path: str, max_length: int = 4096) -> str:
        """A non-empty string of at most ``max_length`` characters."""
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"expected a non-empty string, got {plain(value)}")
        if len(value) > max_length:
            raise self.fail(path, f"is {len(value)} characters long (at most {max_length})")
        return value

    def boolean(self, value: Any, path: str) -> bool:
        """``true`` or ``false`` (not 0/1 or strings)."""
        if not isinstance(value, bool):
            raise self.fail(path, f"expected true or false, got {plain(value)}")
        return value

    def choice(self, value: Any, path: str, choices: Sequence[str], what: str = "value") -> str:
        """A string that is one of ``choices``."""
        text = self.string(value, path)
        if text not in choices:
            raise self.fail(path, f"unknown {what} {text!r}; known: {', '.join(choices)}")
        return text


def describe(value: Any) -> str:
    """What a wrongly typed value is, for messages (``a list of 3 items``, ``a number (5)``)."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean ({value!r})"
    if isinstance(value, (int, float)):
        return f"a number ({plain(value)})"
    if isinstance(value, str):
        return f"text ({plain(value)})" if value else "an empty string"
    if isinstance(value, list):
        return f"a list of {len(value)} items" if value else "an empty list"
    return type(value).__name__
