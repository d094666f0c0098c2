"""A task tree snapshot as indented text, for terminals and logs."""

from __future__ import annotations

from typing import Any


def render_snapshot(snapshot: dict[str, Any]) -> str:
    """``TaskTree.snapshot()`` as a tree: kind or skill, status, owner and preconditions."""
    lines = [f"task {snapshot.get('task', '?')}  version {snapshot['version']}"]
    _render(snapshot["root"], "", "", lines)
    return "\n".join(lines)


def _printable(text: object) -> str:
    """``text`` with control characters escaped, so no id can forge lines or move the cursor."""
    value = str(text)
    return value if value.isprintable() else value.encode("unicode_escape").decode("ascii")


def _render(node: dict[str, Any], lead: str, child_lead: str, lines: list[str]) -> None:
    kind = f"skill {node['skill']}" if node.get("skill") else node["kind"]
    owner = f" by {_printable(node['owner'])}" if node.get("owner") else ""
    needs = node.get("preconditions") or []
    requires = f"  (after {', '.join(needs)})" if needs else ""
    lines.append(f"{lead}{node['id']} [{kind}] {node['status']}{owner}{requires}")
    children = node.get("children") or []
    for k, child in enumerate(children):
        last = k == len(children) - 1
        _render(
            child,
            child_lead + ("`- " if last else "|- "),
            child_lead + ("   " if last else "|  "),
            lines,
        )
