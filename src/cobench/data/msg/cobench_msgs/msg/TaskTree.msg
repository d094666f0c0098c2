# A task tree's state: the snapshot /task_tree/state carries as JSON, flattened. A ROS
# message cannot contain itself, so the nodes come as a list: the root first, then
# depth-first in tree order, each naming its parent and its children.

std_msgs/Header header      # stamp: when the state was published; frame_id: empty
uint64 version              # the tree's version: how many changes it has accepted
string task                 # the task's name
TaskNode[] nodes
