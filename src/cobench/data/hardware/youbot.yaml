# The KUKA youBot arm as its ROS driver names it, for cobench.hardware.RosArmController:
# joint and finger names of youbot_driver_ros_interface (and of the ros2_control youBot
# configurations built on it), the driver's soft joint limits (rad, zero at the mechanical
# stops: the convention of cobench.robot.youbot) and speed limits (rad/s), and the topics of a
# ros2_control JointTrajectoryController and a forward position controller for the gripper,
# relative to the arm's namespace (e.g. /arm_1).
name: youbot
joints:
  - {name: arm_joint_1, lower: 0.0100692, upper: 5.84014, velocity: 1.5708}
  - {name: arm_joint_2, lower: 0.0100692, upper: 2.61799, velocity: 1.5708}
  - {name: arm_joint_3, lower: -5.02655, upper: -0.015708, velocity: 1.5708}
  - {name: arm_joint_4, lower: 0.0221239, upper: 3.4292, velocity: 1.5708}
  - {name: arm_joint_5, lower: 0.110619, upper: 5.64159, velocity: 1.5708}
fingers: [gripper_finger_joint_l, gripper_finger_joint_r]
finger_max: 0.0115          # m, the opening of each finger
topics:
  joint_states: joint_states                          # sensor_msgs/msg/JointState
  trajectory: arm_controller/joint_trajectory         # trajectory_msgs/msg/JointTrajectory
  gripper: gripper_controller/commands                # std_msgs/msg/Float64MultiArray
timeouts:
  state: 0.5                # s without a joint state: the arm is stopped and an error raised
  connect: 5.0              # s to reach the rosbridge server
