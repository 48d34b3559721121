<!-- The project's own 6-axis arm with UR5e dimensions, built from the public Denavit-Hartenberg table
     (standard DH, metres / radians):
         joint  d        a        alpha
         1      0.1625   0        +pi/2
         2      0       -0.425     0
         3      0       -0.3922    0
         4      0.1333   0        +pi/2
         5      0.0997   0        -pi/2
         6      0.0996   0         0
     Body i carries joint i (a hinge about its local z, the DH z_{i-1} axis); its child sits at
     Tz(d_i) Tx(a_i) Rx(alpha_i), so body poses equal the DH frames at q = 0. quat(Rx(+pi/2)) = (0.7071068 0.7071068 0 0).
     Simple capsule/cylinder geoms (not the real shell); a camera on the flange looking along the tool axis (+z of
     the flange frame; a MuJoCo camera looks along its own -z, hence the half-turn about x).
     Geoms are visual only (contype 0): the capture never simulates contacts. -->
<mujoco model="arm_ur5e_dh">
  <compiler angle="radian" autolimits="true"/>
  <asset>
    <material name="arm_grey" rgba="0.72 0.74 0.76 1" specular="0.4" shininess="0.5"/>
    <material name="arm_blue" rgba="0.2 0.45 0.75 1" specular="0.3" shininess="0.5"/>
    <material name="arm_dark" rgba="0.12 0.12 0.13 1" specular="0.3"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0" group="1"/>
    <joint damping="1" armature="0.01"/>
  </default>
  <worldbody>
    <body name="arm_base" pos="0 0 0">
      <geom name="arm_base_geom" type="cylinder" size="0.075 0.03" pos="0 0 0.03" material="arm_dark"/>
      <body name="shoulder_link" pos="0 0 0">
        <joint name="shoulder_pan" axis="0 0 1" range="-3.1416 3.1416"/>
        <geom name="shoulder_geom" type="capsule" fromto="0 0 0.04 0 0 0.1625" size="0.06" material="arm_grey"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.7071068 0.7071068 0 0">
          <joint name="shoulder_lift" axis="0 0 1" range="-3.1416 0"/>
          <geom name="shoulder_joint_geom" type="cylinder" fromto="0 0 -0.07 0 0 0.07" size="0.062" material="arm_blue"/>
          <geom name="upper_arm_geom" type="capsule" fromto="0 0 0 -0.425 0 0" size="0.054" material="arm_grey"/>
          <body name="forearm_link" pos="-0.425 0 0">
            <joint name="elbow" axis="0 0 1" range="-2.8 2.8"/>
            <geom name="elbow_joint_geom" type="cylinder" fromto="0 0 -0.06 0 0 0.06" size="0.05" material="arm_blue"/>
            <geom name="forearm_geom" type="capsule" fromto="0 0 0 -0.3922 0 0" size="0.042" material="arm_grey"/>
            <body name="wrist_1_link" pos="-0.3922 0 0">
              <joint name="wrist_1" axis="0 0 1" range="-6.2832 6.2832"/>
              <geom name="wrist_1_geom" type="capsule" fromto="0 0 -0.02 0 0 0.1333" size="0.038" material="arm_blue"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.7071068 0.7071068 0 0">
                <joint name="wrist_2" axis="0 0 1" range="-6.2832 6.2832"/>
                <geom name="wrist_2_geom" type="capsule" fromto="0 0 -0.02 0 0 0.0997" size="0.038" material="arm_grey"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.7071068 -0.7071068 0 0">
                  <joint name="wrist_3" axis="0 0 1" range="-6.2832 6.2832"/>
                  <geom name="wrist_3_geom" type="cylinder" fromto="0 0 -0.02 0 0 0.0996" size="0.036" material="arm_blue"/>
                  <body name="flange" pos="0 0 0.0996">
                    <!-- A small camera housing on the flange; the lens sits 4 cm out along the tool axis. -->
                    <geom name="camera_housing_geom" type="box" size="0.03 0.025 0.018" pos="0 0 0.018" material="arm_dark"/>
                    <camera name="flange_camera" pos="0 0 0.04" quat="0 1 0 0" fovy="42"/>
                    <site name="flange_camera_site" pos="0 0 0.04" quat="0 1 0 0" size="0.005" group="5"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
