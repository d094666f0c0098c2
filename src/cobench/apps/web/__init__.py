"""The web app: the pages (task tree, live workbench, skill training, virtual Kinect) and the
demo server that runs them with a real-time episode, the training service and the rosbridge
gateway (``cobench.runtime.rosbridge``) in one process.

Nothing is imported here, so loading one part does not load the others.
"""
