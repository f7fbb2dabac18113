<!--
  RadarEye pouring scene (the project's own model; no downloaded assets).
  World: metres, z up, table top at z = 0. The target container stands on the table at the origin; the
  arm's shoulder is beside the table on the -y side. sim/scene.py fills the dollar placeholders (container
  geometry, radar pose, shoulder position) with string.Template before loading.

  Arm: 7 revolute joints sized like a Reachy arm (upper arm 0.28 m, forearm 0.25 m): shoulder pitch, roll,
  arm yaw, elbow pitch, forearm yaw, wrist pitch, wrist roll (about the gripper's approach axis: the pour
  joint). Motor actuators driven by a computed-torque controller tracking an IK trajectory; gravity
  compensation on the arm bodies. Parallel gripper: two slide fingers with position actuators. The source
  cup is rigidly attached to the hand (the grasp is not simulated by friction).

  Collision groups: static scenery contype=1 conaffinity=2; arm, gripper and cup contype=2 conaffinity=1,
  so the arm collides with the table and the target but not with itself.
-->
<mujoco model="radareye_pour">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="$timestep" integrator="implicitfast" gravity="0 0 -9.80665"/>
  <default>
    <geom contype="2" conaffinity="1" condim="3" friction="0.8 0.02 0.001" solref="0.004 1"/>
    <joint damping="0.5" armature="0.02"/>
    <default class="scenery">
      <geom contype="1" conaffinity="2" rgba="0.75 0.7 0.6 1"/>
    </default>
    <default class="glass">
      <geom contype="1" conaffinity="2" rgba="0.7 0.85 0.95 0.4"/>
    </default>
    <default class="cup">
      <geom rgba="0.9 0.9 0.95 0.6" mass="0.004"/>
    </default>
    <default class="link">
      <geom type="capsule" rgba="0.3 0.3 0.35 1"/>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1"/>
    <geom name="table" class="scenery" type="box" pos="0 0 -0.02" size="0.45 0.45 0.02"/>

    <body name="target" pos="$target_x $target_y $target_z">
$target_geoms
    </body>

    <body name="radar" pos="$radar_pos" xyaxes="$radar_xyaxes">
      <geom name="radar_board" type="box" size="0.025 0.02 0.003" contype="0" conaffinity="0" rgba="0.1 0.5 0.1 1"/>
    </body>

    <body name="torso" pos="$shoulder_pos">
      <geom name="torso_geom" class="link" type="box" size="0.05 0.05 0.05" pos="0 -0.06 0" contype="0" conaffinity="0"/>
      <body name="upper_arm" gravcomp="1">
        <joint name="shoulder_pitch" axis="1 0 0"/>
        <joint name="shoulder_roll" axis="0 1 0"/>
        <joint name="arm_yaw" axis="0 0 1"/>
        <geom name="upper_arm_geom" class="link" fromto="0 0 0 0 0 -0.28" size="0.035" mass="1.2"/>
        <body name="forearm" pos="0 0 -0.28" gravcomp="1">
          <joint name="elbow_pitch" axis="1 0 0"/>
          <joint name="forearm_yaw" axis="0 0 1"/>
          <geom name="forearm_geom" class="link" fromto="0 0 0 0 0 -0.25" size="0.03" mass="0.8"/>
          <body name="hand" pos="0 0 -0.25" gravcomp="1">
            <joint name="wrist_pitch" axis="1 0 0"/>
            <joint name="wrist_roll" axis="0 0 1"/>
            <geom name="wrist_geom" class="link" fromto="0 0 0 0 0 -0.03" size="0.028" mass="0.2"/>
            <geom name="palm" type="box" pos="0 0 -0.045" size="0.03 $palm_half_y 0.012" mass="0.25" rgba="0.6 0.6 0.65 1"/>
            <body name="finger_left" pos="0 $finger_y -0.0" gravcomp="1">
              <joint name="finger_left_slide" type="slide" axis="0 1 0" range="0 0.03"/>
              <geom name="finger_left_geom" type="box" pos="0 0.006 $finger_z" size="0.012 0.006 $finger_half_z" mass="0.03" rgba="0.6 0.6 0.65 1"/>
            </body>
            <body name="finger_right" pos="0 -$finger_y -0.0" gravcomp="1">
              <joint name="finger_right_slide" type="slide" axis="0 -1 0" range="0 0.03"/>
              <geom name="finger_right_geom" type="box" pos="0 -0.006 $finger_z" size="0.012 0.006 $finger_half_z" mass="0.03" rgba="0.6 0.6 0.65 1"/>
            </body>
            <body name="source" pos="$cup_pos" xyaxes="0 -1 0 0 0 -1" gravcomp="1">
              <site name="source_frame" size="0.003"/>
              <site name="source_lip" pos="$source_r 0 $source_h" size="0.003"/>
$source_geoms
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_pitch_m" joint="shoulder_pitch"/>
    <motor name="shoulder_roll_m" joint="shoulder_roll"/>
    <motor name="arm_yaw_m" joint="arm_yaw"/>
    <motor name="elbow_pitch_m" joint="elbow_pitch"/>
    <motor name="forearm_yaw_m" joint="forearm_yaw"/>
    <motor name="wrist_pitch_m" joint="wrist_pitch"/>
    <motor name="wrist_roll_m" joint="wrist_roll"/>
    <position name="finger_left_p" joint="finger_left_slide" kp="200" kv="5"/>
    <position name="finger_right_p" joint="finger_right_slide" kp="200" kv="5"/>
  </actuator>
</mujoco>
