<?xml version='1.0' encoding='utf-8'?>
<robot name="pinsts_human">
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
      <material name="human_color">
        <color rgba="0.2 0.4 0.85 1.0"/>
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
      <material name="human_color">
        <color rgba="0.2 0.4 0.85 1.0"/>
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
      <material name="human_color">
        <color rgba="0.2 0.4 0.85 1.0"/>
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
      <material name="human_color">
        <color rgba="0.2 0.4 0.85 1.0"/>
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
      <material name="human_color">
        <color rgba="0.2 0.4 0.85 1.0"/>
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
      <material name="human_color">
        <color rgba="0.2 0.4 0.85 1.0"/>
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
  <link name="hand"/>
  <joint name="ankle" type="revolute">
    <parent link="foot"/>
    <child link="shank"/>
    <origin xyz="0.0 0.0 0.0756" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="400.0" velocity="10.0" lower="-0.7853981633974483" upper="0.5235987755982988"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="knee" type="revolute">
    <parent link="shank"/>
    <child link="thigh"/>
    <origin xyz="0.0 0.0 0.45" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="400.0" velocity="10.0" lower="-2.443460952792061" upper="0.08726646259971647"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="hip" type="revolute">
    <parent link="thigh"/>
    <child link="trunk"/>
    <origin xyz="0.0 0.0 0.432" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="400.0" velocity="10.0" lower="-0.3490658503988659" upper="2.181661564992912"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="trunk"/>
    <child link="upper_arm"/>
    <origin xyz="0.0 0.0 0.54" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="400.0" velocity="10.0" lower="-0.8726646259971648" upper="3.141592653589793"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.0 0.0 0.3294" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit effort="400.0" velocity="10.0" lower="-2.6179938779914944" upper="0.08726646259971647"/>
    <dynamics damping="3.0" friction="0.0"/>
  </joint>
  <joint name="hand_joint" type="fixed">
    <parent link="forearm"/>
    <child link="hand"/>
    <origin xyz="0.0 0.0 0.28800000000000003" rpy="0.0 -0.0 0.0"/>
  </joint>
  <material name="human_color">
    <color rgba="0.2 0.4 0.85 1.0"/>
  </material>
  <material name="com_color">
    <color rgba="0.1 0.1 0.1 1.0"/>
  </material>
</robot>
