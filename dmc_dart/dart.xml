<!--
  Dart throwing domain of da Silva, Konidaris & Barto, "Learning Parameterized Skills" (ICML 2012),
  section 4: a planar three-link arm fixed to the back wall at the centre of a room 4 m wide and
  3 m high, one motor (on the second joint), a dart held at the end of the third link.

  Provenance: written for repro from the paper's description. The physical values follow the
  design measured to work while the domain was built (links, masses, damping, gains, below with
  their reasons); the structure
  follows dm_control's suite (acrobot.xml, reacher.xml): every element named, shared materials,
  two fixed cameras.

  Frame: the arm moves in the world x-z plane (x right, z up, metres). The room spans
  x in [-2, 2], z in [0, 3]; the arm's base is at (0, 1.5), on the back wall (y = 0.15 plane).
  All hinge angles are 0 when the arm hangs straight down; positive angles turn counter-clockwise
  as seen by the "front" camera (hinge axes point along -y).
-->
<mujoco model="dart">
  <!-- Angles in radians: without this MJCF reads degrees and a range of 2.6 locks a joint. -->
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>

  <!--
    dt = 2 ms with the implicitfast integrator: the PD actuator's damping is integrated
    implicitly, stable with kp = 300 / kv = 15 on these inertias.
    Contacts are disabled: nothing in this task touches anything (the arm's reach, 1.2 m from
    (0, 1.5), stays inside the room); the dart's flight and its hit on a wall are handled by the
    task. Joint limits are constraints, not contacts, and stay active.
  -->
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <!-- userdata: [released (0 held / 1 released), hit (0/1), hit_x, hit_z, surface,
       release_time, previous dart x, previous dart z]; the task's per-episode state lives in
       MjData so it is reset together with the physics. -->
  <size nuserdata="8"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.15 0.2"
             width="256" height="256" mark="edge" markrgb="0.2 0.3 0.4"/>
    <material name="floor" texture="grid" texrepeat="4 4" texuniform="true" reflectance="0.1"/>
    <material name="wall" rgba="0.75 0.75 0.72 1"/>
    <material name="back_wall" rgba="0.6 0.62 0.65 1"/>
    <material name="arm" rgba="0.7 0.5 0.3 1"/>
    <material name="joint" rgba="0.3 0.3 0.3 1"/>
    <material name="dart" rgba="0.9 0.1 0.1 1"/>
    <material name="target" rgba="0.1 0.6 0.1 1"/>
    <material name="invisible" rgba="0 0 0 0"/>
  </asset>

  <worldbody>
    <light name="light" pos="0 -3 5" dir="0 0.5 -1" diffuse="0.6 0.6 0.6"/>
    <camera name="front" pos="0 -7.5 1.5" xyaxes="1 0 0 0 0 1" fovy="35"/>
    <camera name="arm_close" pos="0 -4 1.5" xyaxes="1 0 0 0 0 1" fovy="40"/>

    <!-- The room: floor, ceiling, left and right walls, back wall (thin boxes outside the
         x-z rectangle [-2, 2] x [0, 3] so their inner faces are the target surfaces). -->
    <geom name="floor" type="plane" pos="0 0 0" size="2 0.5 0.05" material="floor"/>
    <geom name="ceiling" type="box" pos="0 0 3.025" size="2.05 0.5 0.025" material="wall"/>
    <geom name="left_wall" type="box" pos="-2.025 0 1.5" size="0.025 0.5 1.55" material="wall"/>
    <geom name="right_wall" type="box" pos="2.025 0 1.5" size="0.025 0.5 1.55" material="wall"/>
    <geom name="back_wall" type="box" pos="0 0.175 1.5" size="2.05 0.025 1.55"
          material="back_wall"/>

    <!-- Target board: a disc of radius 5 cm (the paper's success threshold), moved and turned
         by the task in initialize_episode so its face lies on the chosen surface. -->
    <geom name="target" type="cylinder" pos="0 0 3" size="0.05 0.005" material="target"/>

    <!-- The arm. Links 0.5 / 0.4 / 0.3 m, masses 2.0 / 1.2 / 0.6 kg; joint damping
         0.05 / 0.10 / 0.02 N m s/rad (measured: lighter links with a stronger motor gave
         20-70 m/s tip speeds and unstable tracking). -->
    <body name="base" pos="0 0 1.5">
      <geom name="base_mount" type="cylinder" fromto="0 0.15 0 0 0.05 0" size="0.06"
            material="joint" mass="0"/>
      <body name="link1" pos="0 0 0">
        <!-- Joint 1 (shoulder): passive, unlimited. -->
        <joint name="shoulder" type="hinge" axis="0 -1 0" damping="0.05"/>
        <geom name="link1" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" material="arm"
              mass="2.0"/>
        <body name="link2" pos="0 0 -0.5">
          <!-- Joint 2 (elbow): the only actuated joint, limited to +-2.6 rad. -->
          <joint name="elbow" type="hinge" axis="0 -1 0" range="-2.6 2.6" damping="0.10"/>
          <geom name="link2" type="capsule" fromto="0 0 0 0 0 -0.4" size="0.025" material="arm"
                mass="1.2"/>
          <body name="link3" pos="0 0 -0.4">
            <!-- Joint 3 (wrist): passive, limited to +-2.6 rad. -->
            <joint name="wrist" type="hinge" axis="0 -1 0" range="-2.6 2.6" damping="0.02"/>
            <geom name="link3" type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02" material="arm"
                  mass="0.6"/>
            <!-- The held dart's mass (0.1 kg) rides on link 3 while the dart is held; it is
                 drawn by the free "dart" body below, which the task keeps at the hand. -->
            <geom name="dart_held" type="sphere" pos="0 0 -0.3" size="0.02" mass="0.1"
                  material="invisible"/>
            <site name="hand" pos="0 0 -0.3" size="0.01"/>
          </body>
        </body>
      </body>
    </body>

    <!-- The dart as a free body. It touches nothing (contacts are disabled and it is not
         connected to the arm), so while held the task keeps it at the hand without affecting the
         arm; at release it starts from the hand's position and velocity and flies under gravity
         alone (no drag). -->
    <body name="dart" pos="0 0 0.3">
      <freejoint name="dart"/>
      <geom name="dart" type="capsule" fromto="0 0 0.04 0 0 -0.04" size="0.012" material="dart"
            mass="0.1"/>
    </body>
  </worldbody>

  <actuator>
    <!-- The paper's PID tracker on joint 2 with zero integral gain: a position actuator with
         kp = 300 N m/rad and kv = 15 N m s/rad gives torque kp (ctrl - q) - kv q'; fed
         ctrl = q_d + (kv / kp) q_d' it is exactly the PD law kp (q_d - q) + kv (q_d' - q')
         tracking the DMP's desired position and velocity. Torque limited to +-20 N m. -->
    <position name="elbow_motor" joint="elbow" kp="300" kv="15" forcerange="-20 20"
              ctrllimited="false"/>
  </actuator>
</mujoco>
