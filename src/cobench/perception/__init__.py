"""Perception (paper §III-A): the human's gloved hand from RGB-D point clouds, in real time.

Pure numpy and numba: no simulator, no network, no clock (a cloud carries its time). The
camera sources (``cobench.perception.camera_source``: RealSense, Kinect, ROS 2, MCAP) import
their SDKs only when one is opened.

>>> import numpy as np
>>> from cobench.perception import HandTracker
>>> from cobench.perception.fake import Scene, synthetic_cloud
>>> cloud = synthetic_cloud(Scene(gloves=((0.1, -0.1, 0.1),)), 0.0, np.random.default_rng(0))
>>> detection = HandTracker().update(cloud)
>>> [round(float(v), 2) for v in detection.position]
[0.1, -0.1, 0.1]
"""

from cobench.perception.cloud import CloudLike, PointCloud
from cobench.perception.fake import FakeCloudSource, Scene, synthetic_cloud
from cobench.perception.kalman import ConstantVelocityFilter
from cobench.perception.params import DEFAULT_PARAMS, CropBox, HsvRange, TrackerParams
from cobench.perception.tracker import Cluster, Detection, FrameResult, HandTracker, planar_error

__all__ = [
    "DEFAULT_PARAMS",
    "CloudLike",
    "Cluster",
    "ConstantVelocityFilter",
    "CropBox",
    "Detection",
    "FakeCloudSource",
    "FrameResult",
    "HandTracker",
    "HsvRange",
    "PointCloud",
    "Scene",
    "TrackerParams",
    "planar_error",
    "synthetic_cloud",
]
