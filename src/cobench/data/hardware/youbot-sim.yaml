# The simulated youBot arm (cobench node sim-arm --ros, cobench run --arms ros): the names of
# the real driver (as in youbot.yaml) with the joint limits of the youBot URDF
# (youbot_description), which the MuJoCo model and its IK have. The shipped skills reach those
# limits (joint_4 at 3.578 rad in fig5), beyond the driver's soft limits of youbot.yaml.
name: youbot-sim
joints:
  - {name: arm_joint_1, lower: 0.0, upper: 5.899, velocity: 1.5707963}
  - {name: arm_joint_2, lower: 0.0, upper: 2.705, velocity: 1.5707963}
  - {name: arm_joint_3, lower: -5.184, upper: 0.0, velocity: 1.5707963}
  - {name: arm_joint_4, lower: 0.0, upper: 3.578, velocity: 1.5707963}
  - {name: arm_joint_5, lower: 0.0, upper: 5.847, velocity: 1.5707963}
fingers: [gripper_finger_joint_l, gripper_finger_joint_r]
finger_max: 0.0115          # m, the opening of each finger
topics:
  joint_states: joint_states                          # sensor_msgs/msg/JointState
  trajectory: arm_controller/joint_trajectory         # trajectory_msgs/msg/JointTrajectory
  gripper: gripper_controller/commands                # std_msgs/msg/Float64MultiArray
timeouts:
  state: 0.5                # s without a joint state: the arm is stopped and an error raised
  connect: 5.0              # s to reach the rosbridge server
