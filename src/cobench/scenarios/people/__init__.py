"""Simulated people who see only what a person at the table sees.

A person is anything with a ``name`` and ``act(view) -> PersonActions``
(:class:`~cobench.scenarios.people.actions.Human`): each perception tick it gets a
:class:`~cobench.scenarios.people.view.PersonView` (the blocks, the arms as seen, their own
hand, the public tablet, the time) and returns hand motions, tablet taps and reports. The
shipped people draw their intent and their motor traits per episode (``docs/people.md``):

- :class:`~cobench.scenarios.people.instructor.Instructor` (fig4) leads a student robot in an
  order of their own;
- :class:`~cobench.scenarios.people.partner.Partner` (fig5) works alongside with a role of
  their own in mind;
- :class:`~cobench.scenarios.people.student.Student` (fig6) learns from the robot's
  demonstrations and then does each lesson on the blocks;
- :class:`~cobench.scenarios.people.remote.RemotePerson`: a person at the browser.

No module here imports the robot's executive, planner or skills (a test checks it).
"""

from cobench.scenarios.people.actions import (
    HUMAN,
    NOTHING,
    HandMotion,
    HandTo,
    Human,
    HumanError,
    PersonActions,
    TabletOp,
    TabletRequest,
)
from cobench.scenarios.people.traits import MotorTraits
from cobench.scenarios.people.view import ArmSight, BlockSight, PersonView, Tablet, TabletNode

__all__ = [
    "HUMAN",
    "NOTHING",
    "ArmSight",
    "BlockSight",
    "HandMotion",
    "HandTo",
    "Human",
    "HumanError",
    "MotorTraits",
    "PersonActions",
    "PersonView",
    "Tablet",
    "TabletNode",
    "TabletOp",
    "TabletRequest",
]
