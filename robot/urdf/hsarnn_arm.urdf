<?xml version="1.0"?>
<!--
  The arm of the simulated Sport Stacking task: a Franka Emika Panda (7 revolute
  joints) with its parallel gripper (two prismatic fingers, the second mimics the
  first).

  Kinematics are Franka's published modified-DH parameters ("Robot and interface
  specifications", Franka Control Interface documentation):
      joint  a (m)     d (m)   alpha (rad)
        1    0         0.333   0
        2    0         0       -pi/2
        3    0         0.316   pi/2
        4    0.0825    0       pi/2
        5   -0.0825    0.384   -pi/2
        6    0         0       pi/2
        7    0.088     0       pi/2
     flange  0         0.107   0
  written as URDF joint origins, with Franka's joint limits (position, velocity,
  torque). The hand is mounted on the flange turned by -pi/4 about z; the fingers
  slide 0 .. 0.04 m each along the hand's +-y axis from 0.0584 m above the flange.

  Hand frame: the link `tcp`, 0.1034 m along the flange z axis from the flange,
  between the fingertips (Franka's TCP), with the flange's orientation turned by
  -pi/4 (z points out of the gripper, y along the finger motion).

  Shapes are primitives (cylinders and boxes) roughly enclosing the real links, so
  MuJoCo and Pinocchio load this file with no meshes. Masses follow the real arm
  (about 18 kg in all, hand 0.73 kg); inertias are those of the primitive shapes,
  an approximation that matters only to the simulator's dynamics.
-->
<robot name="hsarnn_arm">
  <link name="base">
    <inertial><origin xyz="0 0 0.09"/><mass value="3.0"/><inertia ixx="0.013" iyy="0.013" izz="0.0054" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.06" length="0.18"/></geometry></visual>
    <collision><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.06" length="0.18"/></geometry></collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 -0.07"/><mass value="2.7"/><inertia ixx="0.011" iyy="0.011" izz="0.0049" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.07"/><geometry><cylinder radius="0.06" length="0.14"/></geometry></visual>
    <collision><origin xyz="0 0 -0.07"/><geometry><cylinder radius="0.06" length="0.14"/></geometry></collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/><mass value="2.7"/><inertia ixx="0.025" iyy="0.025" izz="0.0049" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></visual>
    <collision><origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.04 0 -0.04"/><mass value="2.4"/><inertia ixx="0.0068" iyy="0.0068" izz="0.0038" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.07"/><geometry><cylinder radius="0.055" length="0.14"/></geometry></visual>
    <collision><origin xyz="0 0 -0.07"/><geometry><cylinder radius="0.055" length="0.14"/></geometry></collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="-0.04 0.04 0"/><mass value="2.4"/><inertia ixx="0.0068" iyy="0.0068" izz="0.0038" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0"/><geometry><cylinder radius="0.055" length="0.12"/></geometry></visual>
    <collision><origin xyz="0 0 0"/><geometry><cylinder radius="0.055" length="0.12"/></geometry></collision>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0 0.04 -0.13"/><mass value="2.6"/><inertia ixx="0.017" iyy="0.017" izz="0.0033" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.16"/><geometry><cylinder radius="0.05" length="0.24"/></geometry></visual>
    <collision><origin xyz="0 0 -0.16"/><geometry><cylinder radius="0.05" length="0.24"/></geometry></collision>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <link name="link6">
    <inertial><origin xyz="0.044 0 0"/><mass value="1.5"/><inertia ixx="0.0016" iyy="0.0030" izz="0.0030" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></visual>
    <collision><origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>

  <joint name="joint7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <link name="link7">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.45"/><inertia ixx="0.0004" iyy="0.0004" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.045" length="0.1"/></geometry></visual>
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.045" length="0.1"/></geometry></collision>
  </link>

  <joint name="flange" type="fixed">
    <parent link="link7"/><child link="hand"/>
    <origin xyz="0 0 0.107" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0 0 0.03"/><mass value="0.73"/><inertia ixx="0.0026" iyy="0.0004" izz="0.0026" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><box size="0.05 0.2 0.06"/></geometry></visual>
    <collision><origin xyz="0 0 0.03"/><geometry><box size="0.05 0.2 0.06"/></geometry></collision>
  </link>

  <joint name="finger_joint1" type="prismatic">
    <parent link="hand"/><child link="left_finger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="70"/>
  </joint>
  <link name="left_finger">
    <inertial><origin xyz="0 0.0075 0.0225"/><mass value="0.015"/><inertia ixx="3e-6" iyy="3e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.0075 0.0225"/><geometry><box size="0.02 0.015 0.045"/></geometry></visual>
    <collision><origin xyz="0 0.0075 0.0225"/><geometry><box size="0.02 0.015 0.045"/></geometry></collision>
  </link>

  <joint name="finger_joint2" type="prismatic">
    <parent link="hand"/><child link="right_finger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="70"/>
    <mimic joint="finger_joint1" multiplier="1" offset="0"/>
  </joint>
  <link name="right_finger">
    <inertial><origin xyz="0 -0.0075 0.0225"/><mass value="0.015"/><inertia ixx="3e-6" iyy="3e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 -0.0075 0.0225"/><geometry><box size="0.02 0.015 0.045"/></geometry></visual>
    <collision><origin xyz="0 -0.0075 0.0225"/><geometry><box size="0.02 0.015 0.045"/></geometry></collision>
  </link>

  <joint name="tcp_joint" type="fixed">
    <parent link="hand"/><child link="tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
</robot>
