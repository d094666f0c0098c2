# The collaborative workbench as separate processes on one machine (docs/launch.md):
# the task tree manager, the hand tracker on the simulated Kinect, the human's social force,
# the robot's planner (peer mode) and the rosbridge gateway for the pages and roslibpy.
#
#   cobench launch workbench              # or: cobench launch path/to/this.yaml
#
# Every node joins the bus through the launcher at `endpoint` (clients too, e.g.
# TaskTreeClient.connect("tcp/127.0.0.1:7447")) and is restarted with back-off if it crashes. To listen beyond loopback (other machines), set `endpoint` to a LAN address
# and give a token (`--token SECRET` or $COBENCH_TOKEN; every node gets it).
endpoint: tcp/127.0.0.1:7447
stop_timeout: 5
nodes:
  - name: taskmanager
    kind: taskmanager
    args: [--task, construction]
    restart: on-failure
  - name: hand-tracker
    kind: hand-tracker
    args: [--sim]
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
