<?xml version='1.0' encoding='utf-8'?>
<robot name="pinsts_robot">
  <link name="foot">
    <inertial>
      <origin xyz="0.0684 0.0 0.0378" rpy="0.0 -0.0 0.0"/>
      <mass value="2.3200000000000003"/>
      <inertia ixx="0.0076" ixy="0.0" ixz="0.0" iyy="0.0076" iyz="0.0" izz="0.00076"/>
    </inertial>
    <visual name="foot_box">
      <geometry>
        <box size="0.2736 0.09000000000000001 0.0756"/>
      </geometry>
      <origin xyz="0.06839999999999999 0.0 0.0378" rpy="0.0 -0.0 0.0"/>
      <material name="robot_color">
        <color rgba="0.95 0.55 0.1 1.0"/>
      </material>
    </visual>
  </link>
  <link name="shank">
    <inertial>
      <origin xyz="0.0 0.0 0.23940000000000003" rpy="0.0 -0.0 0.0"/>
      <mass value="7.4399999999999995"/>
      <inertia ixx="0.101" ixy="0.0" ixz="0.0" iyy="0.101" iyz="0.0" izz="0.010100000000000001"/>
    </inertial>
    <visual name="shank_body">
      <geometry>
        <cylinder radius="0.045000000000000005" length="0.45"/>
      </geometry>
      <origin xyz="0.0 0.0 0.225" rpy="0.0 -0.0 0.0"/>
      <material name="robot_color">
        <color rgba="0.95 0.55 0.1 1.0"/>
      </material>
    </visual>
    <visual name="shank_com">
      <geometry>
        <sphere radius="0.07200000000000001"/>
      </geometry>
      <origin xyz="0.0 0.0 0.23940000000000003" rpy="0.0 -0.0 0.0"/>
      <material name="com_color">
        <color rgba="0.1 0.1 0.1 1.0"/>
      </material>
    </visual>
  </link>
  <link name="thigh">
    <inertial>
      <origin xyz="0.0 0.0 0.216" rpy="0.0 -0.0 0.0"/>
      <mass value="15.808"/>
      <inertia ixx="0.3004" ixy="0.0" ixz="0.0" iyy="0.3004" iyz="0.0" izz="0.03004"/>
    </inertial>
    <visual name="thigh_body">
      <geometry>
        <cylinder radius="0.045000000000000005" length="0.432"/>
      </geometry>
      <origin xyz="0.0 0.0 0.216" rpy="0.0 -0.0 0.0"/>
      <material name="robot_color">
        <color rgba="0.95 0.55 0.1 1.0"/>
      </material>
    </visual>
    <visual name="thigh_com">
      <geometry>
        <sphere radius="0.07200000000000001"/>
      </geometry>
      <origin xyz="0.0 0.0 0.216" rpy="0.0 -0.0 0.0"/>
      <material name="com_color">
        <color rgba="0.1 0.1 0.1 1.0"/>
      </material>
    </visual>
  </link>
  <link name="trunk">
    <inertial>
      <origin xyz="0.0 0.0 0.2862" rpy="0.0 -0.0 0.0"/>
      <mass value="40.64"/>
      <inertia ixx="1.308" ixy="0.0" ixz="0.0" iyy="1.308" iyz="0.0" izz="0.1308"/>
    </inertial>
    <visual name="trunk_body">
      <geometry>
        <cylinder radius="0.045000000000000005" length="0.54"/>
      </geometry>
      <origin xyz="0.0 0.0 0.27" rpy="0.0 -0.0 0.0"/>
      <material name="robot_color">
        <color rgba="0.95 0.55 0.1 1.0"/>
      </material>
    </visual>
    <visual name="trunk_com">
      <geometry>
        <sphere radius="0.07200000000000001"/>
      </geometry>
      <origin xyz="0.0 0.0 0.2862" rpy="0.0 -0.0 0.0"/>
      <material name="com_color">
        <color rgba="0.1 0.1 0.1 1.0"/>
      </material>
    </visual>
  </link>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.0 0.0 0.14164200000000002" rpy="0.0 -0.0 0.0"/>
      <mass value="4.32"/>
      <inertia ixx="0.0426" ixy="0.0" ixz="0.0" iyy="0.0426" iyz="0.0" izz="0.00426"/>
    </inertial>
    <visual name="upper_arm_body">
      <geometry>
        <cylinder radius="0.045000000000000005" length="0.3294"/>
      </geometry>
      <origin xyz="0.0 0.0 0.1647" rpy="0.0 -0.0 0.0"/>
      <material name="robot_color">
        <color rgba="0.95 0.55 0.1 1.0"/>
      </material>
    </visual>
    <visual name="upper_arm_com">
      <geometry>
        <sphere radius="0.07200000000000001"/>
      </geometry>
      <origin xyz="0.0 0.0 0.14164200000000002" rpy="0.0 -0.0 0.0"/>
      <material name="com_color">
        <color rgba="0.1 0.1 0.1 1.0"/>
      </material>
    </visual>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0.0 0.0 0.11808" rpy="0.0 -0.0 0.0"/>
      <mass value="2.56"/>
      <inertia ixx="0.152" ixy="0.0" ixz="0.0" iyy="0.152" iyz="0.0" izz="0.0152"/>
    </inertial>
    <visual name="forearm_body">
      <geometry>
        <cylinder radius="0.045000000000000005" length="0.28800000000000003"/>
      </geometry>
      <origin xyz="0.0 0.0 0.14400000000000002" rpy="0.0 -0.0 0.0"/>
      <material name="robot_color">
        <color rgba="0.95 0.55 0.1 1.0"/>
      </material>
    </visual>
    <visual name="forearm_com">
      <geometry>
        <sphere radius="0.07200000000000001"/>
      </geometry>
      <origin xyz="0.0 0.0 0.11808" rpy="0.0 -0.0 0.0"/>
      <material name="com_color">
        <color rgba="0.1 0.1 0.1 1.0"/>
      </material>
    </visual>
  </link>
  <link name="end_effector"/>
  <joint name="ankle" type="revolute">
    <parent link="foot"/>
    <child link="shank"/>
    <origin xyz="0.0 0.0 0.0756" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="4600.0" velocity="10.0" lower="-1.0471975511965976" upper="1.0471975511965976"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="shank"/>
    <child link="thigh"/>
    <origin xyz="0.0 0.0 0.45" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="3000.0" velocity="10.0" lower="-2.6179938779914944" upper="0.17453292519943295"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="hip" type="revolute">
    <parent link="thigh"/>
    <child link="trunk"/>
    <origin xyz="0.0 0.0 0.432" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="1500.0" velocity="10.0" lower="-0.5235987755982988" upper="2.6179938779914944"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="trunk"/>
    <child link="upper_arm"/>
    <origin xyz="0.0 0.0 0.54" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="600.0" velocity="10.0" lower="-1.5707963267948966" upper="3.490658503988659"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.0 0.0 0.3294" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="300.0" velocity="10.0" lower="-2.792526803190927" upper="0.17453292519943295"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="end_effector_joint" type="fixed">
    <parent link="forearm"/>
    <child link="end_effector"/>
    <origin xyz="0.0 0.0 0.28800000000000003" rpy="0.0 -0.0 0.0"/>
  </joint>
  <material name="robot_color">
    <color rgba="0.95 0.55 0.1 1.0"/>
  </material>
  <material name="com_color">
    <color rgba="0.1 0.1 0.1 1.0"/>
  </material>
</robot>
