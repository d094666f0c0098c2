# The workbench's nodes in a lab, on real devices (docs/hardware.md): the task tree manager,
# the hand tracker on an Intel RealSense calibrated to the table (cobench calibrate camera
# --out camera.yaml, in the folder you launch from), the human's social force, the robot's
# planner (peer mode) and the rosbridge gateway for the tablet and workbench pages.
#
#   cobench launch lab --check            # the commands it would run
#   cobench launch lab
#
# A Kinect instead: [--camera, kinect, --calibration, camera.yaml]; a camera of a running ROS 2
# system: [--camera, "ros:ws://ROBOT:9090/camera/depth/color/points"]. The robot's arms are
# driven over ROS by cobench.hardware.RosArmController; what runs them in a lab today, and what
# does not yet, is in docs/hardware.md.
endpoint: tcp/127.0.0.1:7447
stop_timeout: 5
nodes:
  - name: taskmanager
    kind: taskmanager
    args: [--task, construction]
    restart: on-failure
  - name: hand-tracker
    kind: hand-tracker
    args: [--camera, realsense, --calibration, camera.yaml]
    restart: on-failure
  - name: social-force
    kind: social-force
    args: [--agent, human]
    restart: on-failure
  - name: planner
    kind: planner
    args: [--mode, peer, --agent, robot]
    restart: on-failure
  - name: gateway
    kind: gateway
    args: [--port, "9090"]
    restart: on-failure
