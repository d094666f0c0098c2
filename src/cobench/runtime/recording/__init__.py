"""Recording bus topics to MCAP, and replaying a recording's decisions (docs/design.md §7).

- :class:`McapRecorder` writes every message of some topics to an MCAP file: the topics that
  carry a ROS 2 type (:data:`.topics.ROS_TYPES`: the hand as ``geometry_msgs/msg/PointStamped``,
  the Kinect cloud as ``sensor_msgs/msg/PointCloud2``, ``/joint_states``, ``/tf``, the social
  force's markers and cobench's own ``cobench_msgs``) in CDR, encoded by ``rosbags``
  (:mod:`.rostypes`), everything else as JSON channels; the file opens in the ``mcap``
  readers, ``rosbags``, ``@mcap/core`` and Foxglove.
- ``/planner/observation`` (:mod:`.observation`) carries each decision with what it was made
  from; :func:`replay` makes every recorded decision again and compares.
- :class:`~cobench.runtime.recording.publisher.EpisodePublisher` (imported from its module: it
  needs the simulator) publishes a simulated episode's topics on its bus.

Commands: ``cobench record`` and ``cobench replay`` (:mod:`.commands`), ``--record`` on
``cobench run`` and ``cobench demo``.
"""

from cobench.runtime.recording.observation import (
    HandWindows,
    ObservationRecordError,
    observation_message,
    rebuild_force,
    rebuild_observation,
    social_force_record,
)
from cobench.runtime.recording.recorder import (
    McapRecorder,
    RecordingError,
    RecordingSummary,
    check_output,
)
from cobench.runtime.recording.replay import (
    Mismatch,
    RecordingReadError,
    ReplayReport,
    iter_topic,
    replay,
)

__all__ = [
    "HandWindows",
    "McapRecorder",
    "Mismatch",
    "ObservationRecordError",
    "RecordingError",
    "RecordingReadError",
    "RecordingSummary",
    "ReplayReport",
    "check_output",
    "iter_topic",
    "observation_message",
    "rebuild_force",
    "rebuild_observation",
    "replay",
    "social_force_record",
]
