<!-- Cooperative box push: three point-mass robots (x/y slide joints, one motor per axis) start
     behind a heavy box (free joint) and push it onto the green goal 1.7 m ahead. Sliding friction on the box (0.5 * 6 kg * g,
     about 29 N) exceeds one robot's 20 N push: at least two robots must push together.
     Collision bits: floor 1, robots 2, box and walls 3, so robots float over the floor
     without friction but hit each other, the box and the walls. -->
<mujoco model="box_push">
  <option timestep="0.01"/>
  <default>
    <joint type="slide" limited="true" range="-1.85 1.85" damping="8"/>
    <motor ctrllimited="true" ctrlrange="-20 20" gear="1"/>
    <default class="robot">
      <geom type="sphere" size="0.1" mass="1" contype="2" conaffinity="2" friction="0.3"/>
    </default>
    <default class="wall">
      <geom type="box" contype="3" conaffinity="3" rgba="0.5 0.5 0.5 1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2.5 2.5 0.1" friction="0.5" contype="1" conaffinity="1" rgba="0.9 0.9 0.85 1"/>
    <geom name="wall_e" class="wall" pos="2.05 0 0.2" size="0.05 2.1 0.2"/>
    <geom name="wall_w" class="wall" pos="-2.05 0 0.2" size="0.05 2.1 0.2"/>
    <geom name="wall_n" class="wall" pos="0 2.05 0.2" size="2.1 0.05 0.2"/>
    <geom name="wall_s" class="wall" pos="0 -2.05 0.2" size="2.1 0.05 0.2"/>
    <site name="goal" type="cylinder" pos="0.9 0 0.15" size="0.25 0.01" rgba="0.2 0.8 0.2 0.5"/>
    <body name="r0" pos="0 0 0.1">
      <joint name="r0_x" axis="1 0 0"/>
      <joint name="r0_y" axis="0 1 0"/>
      <geom class="robot" rgba="0.8 0.2 0.2 1"/>
    </body>
    <body name="r1" pos="0 0 0.1">
      <joint name="r1_x" axis="1 0 0"/>
      <joint name="r1_y" axis="0 1 0"/>
      <geom class="robot" rgba="0.2 0.2 0.8 1"/>
    </body>
    <body name="r2" pos="0 0 0.1">
      <joint name="r2_x" axis="1 0 0"/>
      <joint name="r2_y" axis="0 1 0"/>
      <geom class="robot" rgba="0.8 0.6 0.1 1"/>
    </body>
    <body name="box" pos="0 0 0.15">
      <freejoint name="box"/>
      <geom type="box" size="0.25 0.25 0.15" mass="6" friction="0.5" contype="3" conaffinity="3" rgba="0.6 0.4 0.2 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="r0_fx" joint="r0_x"/>
    <motor name="r0_fy" joint="r0_y"/>
    <motor name="r1_fx" joint="r1_x"/>
    <motor name="r1_fy" joint="r1_y"/>
    <motor name="r2_fx" joint="r2_x"/>
    <motor name="r2_fy" joint="r2_y"/>
  </actuator>
  <keyframe>
    <!-- robots r0 r1 r2 (x y each), then the box (x y z, quaternion w x y z) -->
    <key name="home" qpos="-1.5 -0.26  -1.5 0  -1.5 0.26  -0.8 0 0.15 1 0 0 0"/>
  </keyframe>
</mujoco>
