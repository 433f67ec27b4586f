<!--
  Unitree Go2, 12 DoF, primitive geoms only (no meshes).

  Written for MimicAgent from docs/robots.md (section 1): body tree, joint axes and
  ranges, masses and COMs are those of the reference Go2 MJCF (mujoco_menagerie unitree_go2).
  Inertias are the principal values rotated into the body frame and kept diagonal (the
  off-diagonal terms are < 2 % of the diagonal ones, docs/robots.md 1.4).

  Joint order (qpos after the free joint) follows the body tree: FL, FR, RL, RR x (hip, thigh,
  calf). Actuators use the same order (not Menagerie's FR, FL, RR, RL).

  Legs: position actuators, a PD controller tau = kp (q* - q) - kv qdot with kp 40, kv 1
  (the upper end of the RL range of docs/robots.md 1.5, which keeps the PD sag small), clipped to the
  motor torque limits (hip/thigh 23.7, calf 45.43 N m).

  Collisions: only robot-vs-floor contacts are generated (robot geoms contype 0 /
  conaffinity 1, floor contype 1 / conaffinity 0); there are no self-collisions.

  Timestep 0.004 s: 5 physics steps per 20 ms control step (50 Hz).
-->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" cone="elliptic" impratio="100"/>

  <default>
    <default class="go2">
      <geom contype="0" conaffinity="1" condim="3" friction="0.6" margin="0.001" rgba="0.20 0.20 0.22 1"/>
      <joint type="hinge" damping="0.1" armature="0.01" frictionloss="0.2"/>
      <site size="0.01" rgba="1 0.3 0.1 1" group="4"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-1.0472 1.0472"/>
        <position kp="40" kv="1" forcerange="-23.7 23.7" inheritrange="1"/>
      </default>
      <default class="thigh_front">
        <joint axis="0 1 0" range="-1.5708 3.4907"/>
        <position kp="40" kv="1" forcerange="-23.7 23.7" inheritrange="1"/>
      </default>
      <default class="thigh_rear">
        <joint axis="0 1 0" range="-0.5236 4.5379"/>
        <position kp="40" kv="1" forcerange="-23.7 23.7" inheritrange="1"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-2.7227 -0.83776"/>
        <position kp="40" kv="1" forcerange="-45.43 45.43" inheritrange="1"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.022" pos="-0.002 0 -0.213" friction="0.8 0.02 0.01" priority="1" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="thigh_geom">
        <geom type="box" size="0.017 0.01225 0.1065" pos="0 0 -0.1065" rgba="0.75 0.75 0.78 1"/>
      </default>
      <default class="hip_geom">
        <geom type="cylinder" size="0.046 0.02" quat="0.70710678 0.70710678 0 0" rgba="0.75 0.75 0.78 1"/>
      </default>
      <default class="calf_geom">
        <geom type="capsule" size="0.012"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.38" rgb2="0.24 0.26 0.30" width="512" height="512" mark="edge" markrgb="0.5 0.5 0.5"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
  </asset>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0" condim="3"/>

    <body name="base" pos="0 0 0.289" childclass="go2">
      <freejoint name="root"/>
      <inertial pos="0.021112 0 -0.005366" mass="6.921" diaginertia="0.0244531 0.0980771 0.107027"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057" rgba="0.75 0.75 0.78 1"/>
      <geom name="head" type="cylinder" size="0.05 0.045" pos="0.285 0 0.01" rgba="0.75 0.75 0.78 1"/>
      <site name="imu" pos="-0.02557 0 0.04232"/>

      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial pos="-0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom class="hip_geom" pos="0 0.08 0"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="FL_thigh_joint" class="thigh_front"/>
          <geom name="FL_thigh" class="thigh_geom"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.000622121 -0.141417" mass="0.241352" diaginertia="0.00146356 0.0014901 5.31397e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom class="calf_geom" fromto="0.002 0 -0.005 0.02 0 -0.18"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial pos="-0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom class="hip_geom" pos="0 -0.08 0"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="FR_thigh_joint" class="thigh_front"/>
          <geom name="FR_thigh" class="thigh_geom"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.000622121 -0.141417" mass="0.241352" diaginertia="0.00146356 0.0014901 5.31397e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom class="calf_geom" fromto="0.002 0 -0.005 0.02 0 -0.18"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial pos="0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom class="hip_geom" pos="0 0.08 0"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="RL_thigh_joint" class="thigh_rear"/>
          <geom name="RL_thigh" class="thigh_geom"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.000622121 -0.141417" mass="0.241352" diaginertia="0.00146356 0.0014901 5.31397e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom class="calf_geom" fromto="0.002 0 -0.005 0.02 0 -0.18"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial pos="0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00048 0.000884 0.000596"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom class="hip_geom" pos="0 -0.08 0"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00584 0.0058 0.00103"/>
          <joint name="RR_thigh_joint" class="thigh_rear"/>
          <geom name="RR_thigh" class="thigh_geom"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.000622121 -0.141417" mass="0.241352" diaginertia="0.00146356 0.0014901 5.31397e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom class="calf_geom" fromto="0.002 0 -0.005 0.02 0 -0.18"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot" pos="-0.002 0 -0.213"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="thigh_front"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="thigh_front"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="thigh_rear"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="thigh_rear"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
  </actuator>

  <keyframe>
    <key name="home"
      qpos="0 0 0.289 1 0 0 0
            0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
      ctrl="0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
