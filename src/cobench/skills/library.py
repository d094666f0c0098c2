"""Skills on disk: cobench's own versioned JSON format, one ``<name>.json`` per skill in a
folder (``docs/skill-format.md``).

``skill_to_dict`` / ``skill_from_dict`` are the pure halves; :class:`SkillLibrary` is a folder
of such files, written atomically so a crash leaves the old skill or the new one, never part
of one. The user's library lives in the per-user data folder (``$XDG_DATA_HOME/cobench/skills``);
the skills shipped with the package (``cobench/data/skills/``) are a read-only library.
:func:`load_skill` looks in the user's library first, then in the shipped one.

Confirmed executions are counted into a library's skills with :meth:`SkillLibrary.reinforce`:
a read-modify-write under a lock file beside the skill (``.<name>.json.lock``), so that
libraries in several objects or processes on one folder lose no update, and each one raises
the stored skill's ``revision`` by one.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from contextlib import suppress
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

from cobench.skills._io import (
    Reader,
    hold_lock,
    join,
    read_json,
    type_name,
    write_text_atomic,
)
from cobench.skills.model import Skill, SkillError, SkillState, Transition
from cobench.skills.visits import check_route, check_times, count_execution

__all__ = [
    "FORMAT",
    "NAME_PATTERN",
    "SUFFIX",
    "VERSION",
    "SkillLibrary",
    "SkillNotFoundError",
    "UnknownSkillError",
    "check_skill_name",
    "default_library",
    "dumps_skill",
    "load_skill",
    "shipped_library",
    "skill_from_dict",
    "skill_to_dict",
]

FORMAT = "cobench.skill"
"""The ``format`` value of every skill document."""

VERSION = 1
"""The format version this cobench writes and the only one it reads."""

SUFFIX = ".json"

NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,127}")
"""Skill names that are safe file names everywhere: letters, digits, ``_`` and ``-`` (not
first), at most 128 characters."""

_KEYS = (
    "format",
    "version",
    "revision",
    "name",
    "features",
    "reference",
    "states",
    "transitions",
    "initiate_states",
    "goal_states",
    "preconditions",
    "postconditions",
    "extras",
)
_REQUIRED = ("format", "version", "name", "features", "states")
_STATE_KEYS = ("id", "values", "end_effector", "extras", "visits")
_TRANSITION_KEYS = ("source", "target", "count", "action", "visits")


class SkillNotFoundError(KeyError):
    """No skill of that name in the library (a ``KeyError`` whose message reads plainly)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class UnknownSkillError(SkillNotFoundError, SkillError):
    """An update named a skill the library does not have: bad input, so a ``ValueError``
    (``SkillError``) as well as the ``KeyError`` a lookup raises."""


def check_skill_name(name: Any) -> str:
    """``name`` if it can be a skill's file name (:data:`NAME_PATTERN`), else ``SkillError``."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise SkillError(
            f"skill name {name!r} cannot be a file name: use letters, digits, '_' and '-' "
            f"(not first), at most 128 characters"
        )
    return name


# --- the document ---------------------------------------------------------------------------


def _json_value(value: Any) -> Any:
    """``value`` as plain JSON types (mappings to dicts, tuples to lists), recursively."""
    if isinstance(value, Mapping):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    return value


def _with_visits(document: dict[str, Any], visits: int) -> dict[str, Any]:
    """``document`` with ``"visits"`` added where there were any (0 is left out, so a skill
    never executed has the document it always had)."""
    return {**document, "visits": visits} if visits else document


def skill_to_dict(skill: Skill) -> dict[str, Any]:
    """The version-1 document of ``skill`` (plain JSON types; pure).

    ``revision`` and the ``visits`` of states and transitions are written only where they
    are not 0.
    """
    revision = {"revision": skill.revision} if skill.revision else {}
    return {
        "format": FORMAT,
        "version": VERSION,
        **revision,
        "name": skill.name,
        "features": list(skill.features),
        "reference": skill.reference,
        "states": [
            _with_visits(
                {
                    "id": state.id,
                    "values": dict(state.values),
                    "end_effector": (
                        None if state.end_effector is None else list(state.end_effector)
                    ),
                    "extras": _json_value(state.extras),
                },
                state.visits,
            )
            for state in skill.states.values()
        ],
        "transitions": [
            _with_visits(
                {"source": e.source, "target": e.target, "count": e.count, "action": e.action},
                e.visits,
            )
            for e in skill.transitions
        ],
        "initiate_states": list(skill.initiate_states),
        "goal_states": list(skill.goal_states),
        "preconditions": _json_value(skill.preconditions),
        "postconditions": _json_value(skill.postconditions),
        "extras": _json_value(skill.extras),
    }


def dumps_skill(skill: Skill) -> str:
    """The file text of ``skill``: its document as indented JSON with a final newline.

    ``SkillError`` if its extras or conditions hold something JSON cannot (e.g. a set).
    """
    try:
        return json.dumps(skill_to_dict(skill), indent=2) + "\n"
    except (TypeError, ValueError) as error:
        raise SkillError(f"skill {skill.name!r} cannot be written as JSON: {error}") from None


def _check_version(reader: Reader, document: dict[str, Any]) -> None:
    fmt = reader.field(document, "format", "")
    if fmt != FORMAT:
        reader.fail("format", f"expected {FORMAT!r}, got {fmt!r}: not a cobench skill file")
    version = reader.field(document, "version", "")
    if isinstance(version, bool) or not isinstance(version, int):
        reader.fail("version", f"expected an integer, got {type_name(version)} {version!r}")
    if version != VERSION:
        newer = " (written by a newer cobench: upgrade to read it)" if version > VERSION else ""
        reader.fail(
            "version",
            f"version {version} is not supported{newer}; this cobench reads version {VERSION}",
        )


def _parse_state(reader: Reader, raw: Any, where: str) -> SkillState:
    obj = reader.object(raw, where)
    reader.only(obj, _STATE_KEYS, where)
    sid = reader.string(reader.field(obj, "id", where), join(where, "id"))
    raw_values = reader.object(reader.field(obj, "values", where), join(where, "values"))
    values = {
        feature: reader.number(value, f"{where}.values.{feature}")
        for feature, value in raw_values.items()
    }
    position = obj.get("end_effector")
    end_effector: tuple[float, float, float] | None = None
    if position is not None:
        at = join(where, "end_effector")
        items = reader.array(position, at)
        if len(items) != 3:
            reader.fail(at, f"expected null or [x, y, z] (m), got {len(items)} numbers")
        x, y, z = (reader.number(v, f"{at}[{k}]") for k, v in enumerate(items))
        end_effector = (x, y, z)
    extras = reader.object(obj.get("extras", {}), join(where, "extras"))
    visits = reader.whole(obj.get("visits", 0), join(where, "visits"))
    return SkillState(sid, values, end_effector, extras, visits)


def _parse_transition(reader: Reader, raw: Any, where: str) -> Transition:
    obj = reader.object(raw, where)
    reader.only(obj, _TRANSITION_KEYS, where)
    source = reader.string(reader.field(obj, "source", where), join(where, "source"))
    target = reader.string(reader.field(obj, "target", where), join(where, "target"))
    count = reader.number(obj.get("count", 1.0), join(where, "count"), minimum=0.0)
    action = reader.string(obj.get("action", "SAFESEARCH"), join(where, "action"))
    visits = reader.whole(obj.get("visits", 0), join(where, "visits"))
    return Transition(source, target, count, action, visits)


def skill_from_dict(document: Any, source: str = "<skill>") -> Skill:
    """The skill in a version-1 document (pure).

    Raises:
        SkillError: naming ``source`` and the field (``LeftPickup.json: states[1].values.
            left_arm_joint_2: expected a number, got a string 'x'``), including for another
            ``format`` or an unsupported ``version``.
    """
    reader = Reader(source)
    doc = reader.object(document, "the document")
    _check_version(reader, doc)
    reader.only(doc, _KEYS, "")
    for key in _REQUIRED:
        reader.field(doc, key, "")
    name = reader.string(doc["name"], "name")
    features: list[str] = []
    for k, raw_feature in enumerate(reader.array(doc["features"], "features")):
        feature = reader.string(raw_feature, f"features[{k}]")
        if feature in features:
            reader.fail(f"features[{k}]", f"feature {feature!r} is listed twice")
        features.append(feature)
    reference = doc.get("reference")
    if reference is not None:
        reference = reader.string(reference, "reference")

    states: dict[str, SkillState] = {}
    first: dict[str, int] = {}
    for k, raw in enumerate(reader.array(doc["states"], "states")):
        state = _parse_state(reader, raw, f"states[{k}]")
        if state.id in states:
            reader.fail(
                f"states[{k}].id", f"duplicate state {state.id!r} (also states[{first[state.id]}])"
            )
        unknown = [f for f in state.values if f not in features]
        if unknown:
            reader.fail(f"states[{k}].values.{unknown[0]}", f"not one of the features {features}")
        states[state.id] = state
        first[state.id] = k
    transitions = [
        _parse_transition(reader, raw, f"transitions[{k}]")
        for k, raw in enumerate(reader.array(doc.get("transitions", []), "transitions"))
    ]
    for k, edge in enumerate(transitions):
        for end in ("source", "target"):
            if getattr(edge, end) not in states:
                reader.fail(f"transitions[{k}].{end}", f"unknown state {getattr(edge, end)!r}")
    initiate = reader.ids(doc.get("initiate_states", []), "initiate_states", states.__contains__)
    goals = reader.ids(doc.get("goal_states", []), "goal_states", states.__contains__)
    preconditions = reader.array(doc.get("preconditions", []), "preconditions")
    postconditions = reader.array(doc.get("postconditions", []), "postconditions")
    extras = reader.object(doc.get("extras", {}), "extras")
    revision = reader.whole(doc.get("revision", 0), "revision")
    try:
        return Skill(
            name=name,
            features=tuple(features),
            states=states,
            transitions=tuple(transitions),
            initiate_states=tuple(initiate),
            goal_states=tuple(goals),
            preconditions=tuple(preconditions),
            postconditions=tuple(postconditions),
            reference=reference,
            extras=extras,
            revision=revision,
        )
    except SkillError as error:
        raise SkillError(f"{source}: {error}") from None


# --- the folder -----------------------------------------------------------------------------


class SkillLibrary:
    """A folder of skills, one ``<name>.json`` each (created on the first save).

    Every write is atomic (see :func:`cobench.skills._io.write_text_atomic`). A ``read_only``
    library (the shipped skills) refuses ``save``, ``delete``, ``import_shl``, ``adopt`` and
    ``reinforce`` with ``PermissionError``.
    """

    def __init__(self, directory: str | os.PathLike[str], *, read_only: bool = False) -> None:
        self._directory = Path(directory)
        self._read_only = read_only

    @property
    def directory(self) -> Path:
        """The folder the skills are in."""
        return self._directory

    @property
    def read_only(self) -> bool:
        """Whether this library refuses writes."""
        return self._read_only

    def __repr__(self) -> str:
        flag = ", read_only=True" if self._read_only else ""
        return f"SkillLibrary({str(self._directory)!r}{flag})"

    def path(self, name: str) -> Path:
        """The file of skill ``name`` (``SkillError`` if the name is not a safe file name)."""
        return self._directory / f"{check_skill_name(name)}{SUFFIX}"

    def names(self) -> list[str]:
        """Names of the skills in the library, sorted (none if the folder does not exist)."""
        if not self._directory.is_dir():
            return []
        found = [
            entry.name[: -len(SUFFIX)]
            for entry in self._directory.iterdir()
            if entry.name.endswith(SUFFIX) and entry.is_file()
        ]
        return sorted(name for name in found if NAME_PATTERN.fullmatch(name))

    def __contains__(self, name: object) -> bool:
        return (
            isinstance(name, str)
            and NAME_PATTERN.fullmatch(name) is not None
            and self.path(name).is_file()
        )

    def __len__(self) -> int:
        return len(self.names())

    def load(self, name: str) -> Skill:
        """The skill ``name``.

        Raises:
            SkillNotFoundError: there is no such skill here.
            SkillError: its file is not a valid skill (the message names the file and field).
        """
        path = self.path(name)
        try:
            document, source = read_json(path)
        except FileNotFoundError:
            raise SkillNotFoundError(
                f"no skill {name!r} in {self._directory} (it has {self.names()})"
            ) from None
        skill = skill_from_dict(document, source)
        if skill.name != name:
            raise SkillError(f"{source}: name: {skill.name!r} does not match the file name")
        return skill

    def _writable(self, what: str) -> None:
        if self._read_only:
            raise PermissionError(f"cannot {what}: {self!r} is read-only")

    def save(self, skill: Skill) -> Path:
        """Write ``skill`` as ``<name>.json`` (replacing one of that name); the file's path."""
        self._writable(f"save skill {skill.name!r}")
        path = self.path(skill.name)
        text = dumps_skill(skill)
        self._directory.mkdir(parents=True, exist_ok=True)
        return write_text_atomic(path, text)

    def delete(self, name: str) -> None:
        """Remove skill ``name`` (``SkillNotFoundError`` if there is none)."""
        self._writable(f"delete skill {name!r}")
        path = self.path(name)
        try:
            path.unlink()
        except FileNotFoundError:
            raise SkillNotFoundError(f"no skill {name!r} in {self._directory}") from None

    def lock_path(self, name: str) -> Path:
        """The lock file :meth:`reinforce` and :meth:`adopt` hold while they update ``name``
        (``.<name>.json.lock`` beside it; it stays after them)."""
        return self._directory / f".{check_skill_name(name)}{SUFFIX}.lock"

    def _current(self, name: str, source: SkillLibrary | None) -> Skill:
        """Skill ``name`` of this library, else of ``source``; ``UnknownSkillError`` naming
        where it looked if neither has it."""
        for place in (self, source):
            if place is not None and name in place:
                return place.load(name)
        check_skill_name(name)
        looked = f"{self._directory} (it has {self.names()})"
        if source is not None:
            looked += f" or in {source.directory} (it has {source.names()})"
        raise UnknownSkillError(f"no skill {name!r} in {looked}")

    def adopt(self, name: str, source: SkillLibrary | None = None) -> Skill:
        """Skill ``name`` of this library, copied in from ``source`` (default: the shipped
        skills) first if this library has none. A skill already here is kept as it is.

        This is how a shipped skill becomes one that executions can reinforce: the shipped
        library is package data and read-only.

        Raises:
            PermissionError: this library is read-only.
            UnknownSkillError: neither library has the skill (nothing is written).
        """
        self._writable(f"copy skill {name!r} into it")
        origin = shipped_library() if source is None else source
        self._current(name, origin)
        self._directory.mkdir(parents=True, exist_ok=True)
        with hold_lock(self.lock_path(name)):
            skill = self._current(name, origin)
            if name not in self:
                write_text_atomic(self.path(name), dumps_skill(skill))
        return skill

    def reinforce(
        self,
        name: str,
        states: Iterable[str],
        times: int = 1,
        *,
        source: SkillLibrary | None = None,
    ) -> Skill:
        """Count ``times`` confirmed executions of skill ``name`` through ``states`` and store
        it with its ``revision`` raised by one; the skill as stored.

        The visits of the states and transitions of the route go up by ``times``
        (:func:`cobench.skills.visits.count_execution`); nothing else changes, the played
        path included. The skill is read again and written while holding :meth:`lock_path`,
        so reinforcements through several library objects or processes on this folder all
        count; the write is atomic, so a failure leaves the old file as it was. With
        ``source`` (e.g. :func:`shipped_library`), a skill this library does not have yet is
        copied from there in the same write.

        Raises:
            PermissionError: this library is read-only (the shipped skills): reinforce a
                copy in a user library instead (:meth:`adopt`).
            UnknownSkillError: no such skill here (or in ``source``).
            ValueError: ``times`` is not a whole number >= 1, or ``states`` is not a route
                of the skill's graph from an initiate state
                (:func:`cobench.skills.visits.check_route`). Nothing is written.
            SkillError: the stored skill is not a valid skill file.
        """
        self._writable(f"reinforce skill {name!r}")
        times = check_times(times)
        route = check_route(self._current(name, source), states)
        self._directory.mkdir(parents=True, exist_ok=True)
        with hold_lock(self.lock_path(name)):
            current = self._current(name, source)
            counted = count_execution(current, route, times)
            updated = replace(counted, revision=current.revision + 1)
            write_text_atomic(self.path(name), dumps_skill(updated))
        return updated

    def import_shl(
        self,
        paths: Iterable[str | os.PathLike[str]],
        prefix_map: Mapping[str, str] | None = None,
        *,
        overwrite: bool = False,
    ) -> list[Skill]:
        """Import lab ``.skill`` files and save them; all or nothing.

        Every file is read and checked before anything is written: a broken file, two files
        of one skill name, a name that is not a safe file name, or (unless ``overwrite``) a
        different skill of that name already here raises ``SkillError`` and saves none. If
        writing fails part-way, the skills already written are put back as they were.
        """
        from cobench.skills.shl import import_shl

        self._writable("import skills")
        if isinstance(paths, str | os.PathLike):
            paths = [paths]
        skills: list[Skill] = []
        texts: dict[str, str] = {}
        origin: dict[str, str] = {}
        for raw_path in paths:
            skill = import_shl(raw_path, prefix_map)
            source = os.fspath(raw_path)
            try:
                check_skill_name(skill.name)
            except SkillError as error:
                raise SkillError(f"{source}: name: {error}") from None
            if skill.name in origin:
                raise SkillError(
                    f"{source}: name: skill {skill.name!r} is also in {origin[skill.name]}"
                )
            text = dumps_skill(skill)
            if not overwrite and skill.name in self and not self._holds(skill):
                raise SkillError(
                    f"{source}: the library already has a different skill "
                    f"{skill.name!r} ({self.path(skill.name)}); replace it with "
                    f"overwrite=True (cobench skill import --force)"
                )
            origin[skill.name] = source
            texts[skill.name] = text
            skills.append(skill)
        self._write_all(texts)
        return skills

    def _holds(self, skill: Skill) -> bool:
        """Whether the library's skill of that name equals ``skill`` (False if unreadable)."""
        try:
            return self.load(skill.name) == skill
        except (SkillError, OSError):
            return False

    def _write_all(self, texts: Mapping[str, str]) -> None:
        """Write every ``name → text``; on failure restore the files written so far."""
        self._directory.mkdir(parents=True, exist_ok=True)
        before: dict[str, str | None] = {}
        try:
            for name, text in texts.items():
                path = self.path(name)
                before[name] = path.read_text(encoding="utf-8") if path.is_file() else None
                write_text_atomic(path, text)
        except BaseException:
            for name, old in before.items():
                with suppress(OSError):
                    if old is None:
                        self.path(name).unlink(missing_ok=True)
                    else:
                        write_text_atomic(self.path(name), old)
            raise


def default_library() -> SkillLibrary:
    """The user's library: ``cobench.paths.data_dir() / "skills"``."""
    from cobench.paths import data_dir

    return SkillLibrary(data_dir() / "skills")


def shipped_library() -> SkillLibrary:
    """The skills shipped with the package (``cobench/data/skills/``), read-only."""
    folder = resources.files("cobench.data").joinpath("skills")
    return SkillLibrary(Path(str(folder)), read_only=True)


def load_skill(name: str, library: SkillLibrary | None = None) -> Skill:
    """Skill ``name`` from ``library`` (default: the user's), else from the shipped skills.

    ``SkillNotFoundError`` naming both places if neither has it.
    """
    user = default_library() if library is None else library
    shipped = shipped_library()
    for place in (user, shipped):
        if name in place:
            return place.load(name)
    check_skill_name(name)
    raise SkillNotFoundError(
        f"no skill {name!r} in {user.directory} (has {user.names()}) or among the shipped "
        f"skills in {shipped.directory} (has {shipped.names()})"
    )
