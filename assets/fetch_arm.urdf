<?xml version="1.0"?>
<!-- A Fetch-like 7-DoF arm with a two-finger parallel gripper, for mamic.
     Link offsets and joint limits are Fetch's (fetch_description); collision shapes are
     capsules (cylinders along each link's x axis) sized like Fetch's links. The torso is fixed
     at zero lift, as in Gymnasium-Robotics' Fetch tasks. Coordinates: metres, radians. -->
<robot name="mamic_fetch">
  <link name="base_link">
    <collision><origin xyz="-0.05 0 0.18" rpy="0 0 0"/><geometry><cylinder radius="0.28" length="0.36"/></geometry></collision>
  </link>
  <joint name="torso_fixed_joint" type="fixed"><origin xyz="-0.086875 0 0.37743" rpy="0 0 0"/><parent link="base_link"/><child link="torso_lift_link"/></joint>
  <link name="torso_lift_link">
    <collision><origin xyz="-0.02 0 0.17" rpy="0 0 0"/><geometry><box size="0.22 0.34 0.34"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute"><origin xyz="0.119525 0 0.34858" rpy="0 0 0"/><parent link="torso_lift_link"/><child link="shoulder_pan_link"/><axis xyz="0 0 1"/><limit lower="-1.6056" upper="1.6056" effort="100" velocity="2"/></joint>
  <link name="shoulder_pan_link">
    <collision><origin xyz="0.0585 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.065" length="0.117"/></geometry></collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute"><origin xyz="0.117 0 0.06" rpy="0 0 0"/><parent link="shoulder_pan_link"/><child link="shoulder_lift_link"/><axis xyz="0 1 0"/><limit lower="-1.221" upper="1.518" effort="100" velocity="2"/></joint>
  <link name="shoulder_lift_link">
    <collision><origin xyz="0.1095 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.06" length="0.219"/></geometry></collision>
  </link>
  <joint name="upperarm_roll_joint" type="revolute"><origin xyz="0.219 0 0" rpy="0 0 0"/><parent link="shoulder_lift_link"/><child link="upperarm_roll_link"/><axis xyz="1 0 0"/><limit lower="-6.2832" upper="6.2832" effort="100" velocity="2"/></joint>
  <link name="upperarm_roll_link">
    <collision><origin xyz="0.0665 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.055" length="0.133"/></geometry></collision>
  </link>
  <joint name="elbow_flex_joint" type="revolute"><origin xyz="0.133 0 0" rpy="0 0 0"/><parent link="upperarm_roll_link"/><child link="elbow_flex_link"/><axis xyz="0 1 0"/><limit lower="-2.251" upper="2.251" effort="100" velocity="2"/></joint>
  <link name="elbow_flex_link">
    <collision><origin xyz="0.0985 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.055" length="0.197"/></geometry></collision>
  </link>
  <joint name="forearm_roll_joint" type="revolute"><origin xyz="0.197 0 0" rpy="0 0 0"/><parent link="elbow_flex_link"/><child link="forearm_roll_link"/><axis xyz="1 0 0"/><limit lower="-6.2832" upper="6.2832" effort="100" velocity="2"/></joint>
  <link name="forearm_roll_link">
    <collision><origin xyz="0.06225 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.05" length="0.1245"/></geometry></collision>
  </link>
  <joint name="wrist_flex_joint" type="revolute"><origin xyz="0.1245 0 0" rpy="0 0 0"/><parent link="forearm_roll_link"/><child link="wrist_flex_link"/><axis xyz="0 1 0"/><limit lower="-2.16" upper="2.16" effort="100" velocity="2"/></joint>
  <link name="wrist_flex_link">
    <collision><origin xyz="0.06925 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.045" length="0.1385"/></geometry></collision>
  </link>
  <joint name="wrist_roll_joint" type="revolute"><origin xyz="0.1385 0 0" rpy="0 0 0"/><parent link="wrist_flex_link"/><child link="wrist_roll_link"/><axis xyz="1 0 0"/><limit lower="-6.2832" upper="6.2832" effort="100" velocity="2"/></joint>
  <link name="wrist_roll_link">
    <collision><origin xyz="0.035 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.04" length="0.07"/></geometry></collision>
  </link>
  <!-- gripper_link: x points along the approach direction (down, in the tasks); the grip point
       (Fetch's site robot0:grip) is 0.02 m further along x. -->
  <joint name="gripper_axis" type="fixed"><origin xyz="0.16645 0 0" rpy="0 0 0"/><parent link="wrist_roll_link"/><child link="gripper_link"/></joint>
  <link name="gripper_link">
    <inertial><origin xyz="-0.0264 0 0"/><mass value="10"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
    <collision><origin xyz="-0.0464 0 0" rpy="0 0 0"/><geometry><box size="0.04 0.13 0.05"/></geometry></collision>
  </link>
  <joint name="grip_site_joint" type="fixed"><origin xyz="0.02 0 0" rpy="0 0 0"/><parent link="gripper_link"/><child link="grip_site"/></joint>
  <link name="grip_site"/>
  <!-- Fingers: prismatic, 0 (closed, inner faces touching) to 0.05 m open each. Each finger box is
       6 cm long along x, 1.4 cm thick along y, 2.7 cm wide; its tip is 1.36 cm past the grip point. -->
  <joint name="r_gripper_finger_joint" type="prismatic"><origin xyz="0.0036 0.007 0" rpy="0 0 0"/><parent link="gripper_link"/><child link="r_gripper_finger_link"/><axis xyz="0 1 0"/><limit lower="0" upper="0.05" effort="60" velocity="0.2"/></joint>
  <link name="r_gripper_finger_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.06 0.014 0.027"/></geometry></collision>
  </link>
  <joint name="l_gripper_finger_joint" type="prismatic"><origin xyz="0.0036 -0.007 0" rpy="0 0 0"/><parent link="gripper_link"/><child link="l_gripper_finger_link"/><axis xyz="0 -1 0"/><limit lower="0" upper="0.05" effort="60" velocity="0.2"/></joint>
  <link name="l_gripper_finger_link">
    <inertial><origin xyz="0 0 0"/><mass value="0.2"/><inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.06 0.014 0.027"/></geometry></collision>
  </link>
</robot>
