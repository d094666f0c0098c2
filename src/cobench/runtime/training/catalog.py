"""The skills the training page can list, show and play: the library's, then those shipped
with the package that the library does not shadow."""

from __future__ import annotations

from typing import Any

from cobench.runtime.training.messages import check_fields, string
from cobench.runtime.training.names import LIST, SHOW
from cobench.skills.features import feature_arm
from cobench.skills.library import (
    SkillLibrary,
    SkillNotFoundError,
    check_skill_name,
    skill_to_dict,
)
from cobench.skills.model import Skill, SkillError

__all__ = ["SkillCatalog"]


class SkillCatalog:
    """Skill lookup across ``library`` and, if given, the ``shipped`` skills."""

    def __init__(self, library: SkillLibrary, shipped: SkillLibrary | None) -> None:
        self.library = library
        self.shipped = shipped

    def find(self, name: Any) -> tuple[Skill, str, SkillLibrary]:
        """The skill ``name`` (the library's, else the shipped one), where it came from
        (``"library"`` or ``"shipped"``) and the library holding it."""
        name = string(name, "name")
        check_skill_name(name)
        for source, library in self._libraries():
            if name in library:
                return library.load(name), source, library
        raise SkillNotFoundError(f"no skill {name!r}; the skills are {self._names()}")

    def list_skills(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/skills/list``: each skill's name, source, arm and size (or why it cannot load)."""
        check_fields(LIST, request, ())
        skills: list[dict[str, Any]] = []
        seen: set[str] = set()
        for source, library in self._libraries():
            for name in library.names():
                if name in seen:
                    continue
                seen.add(name)
                entry: dict[str, Any] = {"name": name, "source": source}
                try:
                    skill = library.load(name)
                except (SkillError, OSError) as error:
                    entry["error"] = str(error)
                else:
                    entry.update(
                        arm=feature_arm(skill.features),
                        features=len(skill.features),
                        states=len(skill.states),
                        goals=len(skill.goal_states),
                        path=len(skill.path()),
                    )
                skills.append(entry)
        return {"skills": skills}

    def show_skill(self, request: dict[str, Any]) -> dict[str, Any]:
        """``/skills/show``: one skill's JSON, where it is, its path and its arm."""
        check_fields(SHOW, request, ("name",))
        skill, source, library = self.find(request["name"])
        return {
            "skill": skill_to_dict(skill),
            "source": source,
            "file": str(library.path(skill.name)),
            "path": list(skill.path()),
            "arm": feature_arm(skill.features),
        }

    def _libraries(self) -> list[tuple[str, SkillLibrary]]:
        places = [("library", self.library)]
        if self.shipped is not None:
            places.append(("shipped", self.shipped))
        return places

    def _names(self) -> list[str]:
        return sorted({n for _, library in self._libraries() for n in library.names()})
