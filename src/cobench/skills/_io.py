"""Reading and writing skill files: strict JSON parsing, field-by-field checks that name the
file and the field, atomic writes and a lock for read-modify-write updates. Shared by the lab
format and the library format."""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, NoReturn

from cobench.skills.model import SkillError

MAX_DEPTH = 64
"""Most levels of nested arrays and objects in a skill file (the lab's files have eight): a
deeper document would exhaust the stack of the code that copies and writes it."""

_SURROGATE = re.compile("[\ud800-\udfff]")


class _DuplicateKeyError(Exception):
    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _unique_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    found: dict[str, Any] = {}
    for key, value in pairs:
        if key in found:
            raise _DuplicateKeyError(key)
        found[key] = value
    return found


def read_json(path: str | os.PathLike[str]) -> tuple[Any, str]:
    """The JSON document in ``path`` and the name errors use for it.

    ``FileNotFoundError`` (or another ``OSError``) if it cannot be read; ``SkillError`` naming
    the file if it is not UTF-8, not JSON, or repeats a key within an object (which a plain
    ``json.load`` would silently resolve to the last value).
    """
    source = os.fspath(path)
    raw = Path(source).read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SkillError(f"{source}: not UTF-8 text ({error})") from None
    return parse_json(text, source), source


def parse_json(text: str, source: str) -> Any:
    """``text`` parsed as JSON; ``SkillError`` naming ``source`` if it is not JSON, nests
    deeper than :data:`MAX_DEPTH`, or holds what could not be written back (a number of
    thousands of digits, a lone UTF-16 surrogate such as ``"\\ud800"``)."""
    try:
        document = json.loads(text, object_pairs_hook=_unique_pairs)
    except json.JSONDecodeError as error:
        raise SkillError(
            f"{source}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}"
        ) from None
    except _DuplicateKeyError as error:
        raise SkillError(f"{source}: key {error.key!r} appears twice in one JSON object") from None
    except RecursionError:
        raise SkillError(
            f"{source}: nested too deeply to read: expected at most {MAX_DEPTH} levels of "
            "arrays and objects"
        ) from None
    except ValueError as error:  # json's limit on the digits of an int
        raise SkillError(f"{source}: a number cannot be read: {error}") from None
    _check_values(document, source)
    return document


def _check_values(document: Any, source: str) -> None:
    """``SkillError`` if ``document`` nests deeper than :data:`MAX_DEPTH` or has a string
    that is not Unicode text (a lone surrogate, which UTF-8 cannot encode)."""
    pending: list[tuple[Any, int]] = [(document, 0)]
    while pending:
        value, depth = pending.pop()
        if isinstance(value, dict | list):
            if depth >= MAX_DEPTH:
                raise SkillError(
                    f"{source}: nested more than {MAX_DEPTH} levels of arrays and objects deep"
                )
            if isinstance(value, dict):
                pending.extend((key, depth) for key in value)
                pending.extend((item, depth + 1) for item in value.values())
            else:
                pending.extend((item, depth + 1) for item in value)
        elif isinstance(value, str) and _SURROGATE.search(value):
            raise SkillError(
                f"{source}: the string {value[:40]!r} holds a lone UTF-16 surrogate: expected "
                "Unicode text"
            )


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` so that readers see the old file or the new one, never a part.

    The text goes to a temporary file in the same folder, is flushed and synced, replaces
    ``path`` in one rename, and the folder is synced so the rename survives a power cut. If
    anything fails the temporary file is removed and the old file is left as it was.
    """
    target = Path(path)
    fd, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        with suppress(OSError):
            os.unlink(temporary)
        raise
    sync_folder(target.parent)
    return target


@contextmanager
def hold_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive lock on the file ``path`` (created empty if missing) while inside.

    An advisory ``flock``: every process or library object that updates through the same
    lock file waits for the one holding it, so a read-modify-write inside cannot be lost to
    another one. The lock is released when the block ends, however it ends; the lock file
    stays (removing it could let two holders lock different files of one name).
    """
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


def sync_folder(folder: Path) -> None:
    """fsync a folder so renames in it are durable (a no-op where folders cannot be opened)."""
    if os.name != "posix":  # pragma: no cover - Windows cannot open folders
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def type_name(value: Any) -> str:
    """A JSON reader's name for the type of ``value``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


class Reader:
    """Checks on a parsed document; every failure is a ``SkillError`` ``"{source}: {where}: ..."``.

    ``where`` is the field's path in the document, e.g. ``StateGraph.InternalStates[2].Hash``.
    """

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, message: str) -> NoReturn:
        """Raise the error for ``where``."""
        prefix = f"{self.source}: {_printable(where)}: " if where else f"{self.source}: "
        raise SkillError(prefix + message)

    def object(self, value: Any, where: str) -> dict[str, Any]:
        """``value`` if it is a JSON object."""
        if not isinstance(value, dict):
            self.fail(where, f"expected an object, got {type_name(value)}")
        return value

    def array(self, value: Any, where: str) -> list[Any]:
        """``value`` if it is a JSON array."""
        if not isinstance(value, list):
            self.fail(where, f"expected an array, got {type_name(value)}")
        return value

    def string(self, value: Any, where: str, *, empty: bool = False) -> str:
        """``value`` if it is a string (non-empty unless ``empty``)."""
        if not isinstance(value, str):
            self.fail(where, f"expected a string, got {type_name(value)}")
        if not value and not empty:
            self.fail(where, "expected a non-empty string")
        return value

    def number(self, value: Any, where: str, *, minimum: float | None = None) -> float:
        """``value`` as a float if it is a finite JSON number (not a boolean), ``>= minimum``."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(where, f"expected a number, got {type_name(value)} {value!r}")
        number = float(value)
        if not math.isfinite(number):
            self.fail(where, f"expected a finite number, got {value!r}")
        if minimum is not None and number < minimum:
            self.fail(where, f"expected a number >= {minimum:g}, got {value!r}")
        return number

    def whole(self, value: Any, where: str) -> int:
        """``value`` if it is a whole JSON number >= 0 (a count; not a boolean, not ``1.0``)."""
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(where, f"expected a whole number >= 0, got {type_name(value)} {value!r}")
        if value < 0:
            self.fail(where, f"expected a whole number >= 0, got {value!r}")
        return value

    def field(self, obj: dict[str, Any], key: str, where: str) -> Any:
        """``obj[key]``; an error naming ``where.key`` if it is missing."""
        if key not in obj:
            self.fail(join(where, key), "missing (a required field)")
        return obj[key]

    def only(self, obj: dict[str, Any], allowed: Iterable[str], where: str) -> None:
        """An error if ``obj`` has a key outside ``allowed``."""
        known = list(allowed)
        for key in obj:
            if key not in known:
                self.fail(join(where, key), f"unknown field (expected one of {known})")

    def ids(
        self, value: Any, where: str, known: Callable[[str], bool], *, what: str = "state"
    ) -> list[str]:
        """``value`` if it is an array of strings that each satisfy ``known``."""
        out: list[str] = []
        for k, item in enumerate(self.array(value, where)):
            sid = self.string(item, f"{where}[{k}]")
            if not known(sid):
                self.fail(f"{where}[{k}]", f"unknown {what} {sid!r}")
            out.append(sid)
        return out


def _printable(text: str) -> str:
    """``text`` with its control characters escaped (a key ``"\\n"`` reads ``\\n``), so an
    error naming a field is one line whatever the field is called."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in text)


def join(where: str, key: str) -> str:
    """The path of field ``key`` inside the field ``where``."""
    return f"{where}.{key}" if where else key
