"""Real hardware behind the project's boundaries: arms over ROS 2 (``RosArmController``, any
ros2_control arm through its rosbridge server) and the profiles that describe them.

An adapter layer beside the simulator and perception: it may use network client libraries,
each imported only when its part is used (``pip install 'cobench[ros]'``).
"""

from cobench.hardware.profile import (
    ProfileError,
    RosArmProfile,
    RosTopics,
    load_profile,
    profile_argument,
    profile_from_dict,
    shipped_profile,
    youbot_profile,
)

__all__ = [
    "ProfileError",
    "RosArmProfile",
    "RosTopics",
    "load_profile",
    "profile_argument",
    "profile_from_dict",
    "shipped_profile",
    "youbot_profile",
]
