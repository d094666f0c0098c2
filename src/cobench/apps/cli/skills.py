"""The ``cobench skill import|list|show|reinforce`` commands.

Exit status: 0 done; 2 bad input (a broken or missing file, an unknown skill, a bad option),
with the message on stderr; 1 a failure to write the library.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cobench.apps.cli import options

if TYPE_CHECKING:
    from cobench.skills.library import SkillLibrary
    from cobench.skills.model import Skill

BAD_INPUT = 2
FAILED = 1


def add_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register ``skill`` (``import``, ``list``, ``show``, ``reinforce``) on the ``cobench``
    parser."""
    skill = commands.add_parser(
        "skill",
        help="import, list, show and reinforce keyframe skills",
        description="Keyframe skills in your library (default $XDG_DATA_HOME/cobench/skills, "
        "i.e. ~/.local/share/cobench/skills) and those shipped with cobench.",
    )
    actions = skill.add_subparsers(dest="skill_command", metavar="ACTION", required=True)
    library_help = "the library folder (default: your per-user library)"

    imports = actions.add_parser(
        "import",
        help="import the lab's .skill files into the library",
        description="Reads .skill files of the authors' lab (the SHL JSON format) and saves "
        "each as NAME.json in the library. All or nothing: if one file is broken, none is "
        "saved.",
    )
    imports.add_argument("files", nargs="+", type=Path, metavar="FILE", help=".skill files")
    imports.add_argument(
        "--prefix",
        action="append",
        default=[],
        metavar="LAB=ARM",
        help="map a lab sensor prefix to one of our arms, e.g. GLaDOS=right_arm (repeatable; "
        "default GLaDOS=left_arm)",
    )
    imports.add_argument("--library", type=Path, metavar="DIR", help=library_help)
    imports.add_argument(
        "--force", action="store_true", help="replace a different skill of the same name"
    )
    imports.set_defaults(handler=run_import)

    listing = actions.add_parser(
        "list",
        help="list the skills",
        description="Lists the skills in the library (and, without --library, the shipped "
        "ones; yours take precedence over a shipped skill of the same name).",
    )
    listing.add_argument("--library", type=Path, metavar="DIR", help=library_help)
    options.add_json(listing, "print JSON")
    listing.set_defaults(handler=run_list)

    show = actions.add_parser(
        "show",
        help="show one skill: features, states, most reinforced path, transitions, visits",
        description="Shows a skill from the library (without --library: yours, else the "
        "shipped one).",
    )
    show.add_argument("name", metavar="NAME", help="the skill's name")
    show.add_argument("--library", type=Path, metavar="DIR", help=library_help)
    options.add_json(show, "print JSON")
    show.set_defaults(handler=run_show)

    reinforce = actions.add_parser(
        "reinforce",
        help="count confirmed executions of a skill along the path it plays",
        description="Counts TIMES confirmed executions of the skill along its played path "
        "into the library: the visits of its states and transitions go up, its revision by "
        "one, its keyframes and path stay. A shipped skill is copied into the library first "
        "(the shipped skills are read-only).",
    )
    reinforce.add_argument("name", metavar="NAME", help="the skill's name")
    reinforce.add_argument("--library", type=Path, metavar="DIR", help=library_help)
    reinforce.add_argument(
        "--times",
        type=int,
        default=1,
        metavar="N",
        help="how many confirmed executions to count (default 1)",
    )
    reinforce.set_defaults(handler=run_reinforce)


def _error(command: str, message: object) -> None:
    print(f"cobench skill {command}: {message}", file=sys.stderr)


def parse_prefixes(items: Sequence[str]) -> dict[str, str] | None:
    """``["GLaDOS=right_arm", ...]`` as a prefix map (None for none); ``ValueError`` if bad."""
    if not items:
        return None
    mapping: dict[str, str] = {}
    for item in items:
        lab, sep, arm = item.partition("=")
        lab, arm = lab.strip(), arm.strip()
        if not (sep and lab and arm):
            raise ValueError(f"--prefix {item!r}: expected LAB=ARM, e.g. GLaDOS=left_arm")
        if lab in mapping:
            raise ValueError(f"--prefix {item!r}: prefix {lab!r} is already mapped")
        mapping[lab] = arm
    return mapping


def _libraries(directory: Path | None) -> list[SkillLibrary]:
    from cobench.skills.library import SkillLibrary, default_library, shipped_library

    if directory is not None:
        return [SkillLibrary(directory)]
    return [default_library(), shipped_library()]


def run_import(args: argparse.Namespace) -> int:
    """Import ``args.files`` into the library."""
    from cobench.skills.library import SkillLibrary, default_library
    from cobench.skills.model import SkillError

    try:
        prefix_map = parse_prefixes(args.prefix)
    except ValueError as error:
        _error("import", error)
        return BAD_INPUT
    library = default_library() if args.library is None else SkillLibrary(args.library)
    try:
        skills = library.import_shl(args.files, prefix_map, overwrite=args.force)
    except SkillError as error:
        _error("import", error)
        return BAD_INPUT
    except FileNotFoundError as error:
        _error("import", f"no such file: {error.filename}")
        return BAD_INPUT
    except OSError as error:
        _error("import", error)
        return FAILED
    for skill in skills:
        print(
            f"imported {skill.name}: {len(skill.features)} features, {len(skill.states)} "
            f"states, {len(skill.goal_states)} goal states -> {library.path(skill.name)}"
        )
    return 0


def run_list(args: argparse.Namespace) -> int:
    """List the skills: name, feature, state and goal counts."""
    from cobench.skills.model import SkillError

    rows: list[dict[str, Any]] = []
    status = 0
    seen: set[str] = set()
    for library in _libraries(args.library):
        for name in library.names():
            if name in seen:
                continue
            seen.add(name)
            try:
                skill = library.load(name)
            except (SkillError, OSError) as error:
                _error("list", error)
                status = BAD_INPUT
                continue
            rows.append(
                {
                    "name": name,
                    "features": len(skill.features),
                    "states": len(skill.states),
                    "goal_states": len(skill.goal_states),
                    "file": str(library.path(name)),
                    "shipped": library.read_only,
                }
            )
    if args.json:
        print(json.dumps(rows, indent=2))
    elif not rows:
        where = " or ".join(str(lib.directory) for lib in _libraries(args.library))
        print(f"no skills in {where}")
    else:
        width = max(len("NAME"), *(len(row["name"]) for row in rows))
        print(f"{'NAME':<{width}}  FEATURES  STATES  GOALS  FROM")
        for row in rows:
            origin = "shipped" if row["shipped"] else str(Path(row["file"]).parent)
            print(
                f"{row['name']:<{width}}  {row['features']:>8}  {row['states']:>6}  "
                f"{row['goal_states']:>5}  {origin}"
            )
    return status


def _find(name: str, directory: Path | None) -> tuple[Skill, Path]:
    from cobench.skills.library import SkillNotFoundError, check_skill_name

    check_skill_name(name)
    libraries = _libraries(directory)
    for library in libraries:
        if name in library:
            return library.load(name), library.path(name)
    places = " or ".join(f"{lib.directory} (has {lib.names()})" for lib in libraries)
    raise SkillNotFoundError(f"no skill {name!r} in {places}")


def _describe(skill: Skill, file: Path) -> str:
    def number(value: float) -> str:
        return f"{value:.6g}"

    lines = [f"{skill.name}  ({file})"]
    lines.append(f"features ({len(skill.features)}): {', '.join(skill.features)}")
    if skill.reference is not None:
        lines.append(f"reference: {skill.reference}")
    lines.append(f"initiate states: {', '.join(skill.initiate_states) or '-'}")
    lines.append(f"goal states: {', '.join(skill.goal_states) or '-'}")
    route = skill.path()
    lines.append(f"path ({len(route)}): {' -> '.join(route) or '-'}")
    lines.append(f"revision: {skill.revision}")
    for label, conditions in (
        ("preconditions", skill.preconditions),
        ("postconditions", skill.postconditions),
    ):
        if conditions:
            lines.append(f"{label}: {json.dumps(list(conditions))}")
    lines.append(f"states ({len(skill.states)}):")
    width = max([len("end effector"), *(len(f) for f in skill.features)])
    for sid, state in skill.states.items():
        roles = [
            r
            for r, on in (("initiate", skill.is_initiate(sid)), ("goal", skill.is_goal(sid)))
            if on
        ]
        role_text = f"  ({', '.join(roles)})" if roles else ""
        lines.append(f"  {sid}{role_text}  visits {state.visits}")
        for feature, value in state.values.items():
            lines.append(f"    {feature:<{width}}  {number(value)}")
        if state.end_effector is not None:
            x, y, z = state.end_effector
            lines.append(
                f"    {'end effector':<{width}}  ({number(x)}, {number(y)}, {number(z)}) m"
            )
    lines.append(f"transitions ({len(skill.transitions)}):")
    for edge in skill.transitions:
        lines.append(
            f"  {edge.source} -> {edge.target}  count {edge.count:g}  {edge.action}  "
            f"visits {edge.visits}"
        )
    return "\n".join(lines)


def run_show(args: argparse.Namespace) -> int:
    """Show one skill."""
    from cobench.skills.library import SkillNotFoundError, skill_to_dict
    from cobench.skills.model import SkillError

    try:
        skill, file = _find(args.name, args.library)
    except (SkillNotFoundError, SkillError) as error:
        _error("show", error)
        return BAD_INPUT
    except OSError as error:
        _error("show", error)
        return FAILED
    if args.json:
        document = {"file": str(file), "path": list(skill.path()), "skill": skill_to_dict(skill)}
        print(json.dumps(document, indent=2))
    else:
        print(_describe(skill, file))
    return 0


def run_reinforce(args: argparse.Namespace) -> int:
    """Count ``args.times`` confirmed executions of skill ``args.name`` along its path."""
    from cobench.skills.library import (
        SkillLibrary,
        SkillNotFoundError,
        default_library,
        shipped_library,
    )

    library = default_library() if args.library is None else SkillLibrary(args.library)
    shipped = shipped_library()
    copied = args.name not in library
    try:
        played = next((lib for lib in (library, shipped) if args.name in lib), None)
        route = () if played is None else played.load(args.name).path()
        skill = library.reinforce(args.name, route, args.times, source=shipped)
    except (SkillNotFoundError, ValueError) as error:
        _error("reinforce", error)
        return BAD_INPUT
    except OSError as error:
        _error("reinforce", error)
        return FAILED
    origin = " (copied from the shipped skills)" if copied else ""
    print(
        f"reinforced {skill.name}{origin}: {args.times} confirmed execution(s) along its path "
        f"of {len(route)} states, revision {skill.revision} -> {library.path(skill.name)}"
    )
    return 0
