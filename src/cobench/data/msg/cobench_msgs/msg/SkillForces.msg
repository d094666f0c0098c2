# One scored skill of a candidate role: the social force at each of its keyframes.

string skill                # the skill node id
float64[] keyframe_forces   # in path order, each in [0, 1]; empty for a skill without positions
