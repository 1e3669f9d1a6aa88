<!-- Three-chain RRR planar parallel manipulator: 2 DOF, 3 motors (redundantly actuated).
     Geometry, masses and friction values and the reason for each: README.md. -->
<mujoco model="planar_pm">
  <compiler angle="radian" autolimits="true"/>

  <!-- Euler: its joint damping is integrated implicitly, and implicitfast gave the same
       trajectories on this model. Dense Jacobian: clfadapt.robots reads efc_J as a dense
       (nefc, nv) block. Planar mechanism: no gravity, no contacts. -->
  <option timestep="0.001" integrator="Euler" gravity="0 0 0" jacobian="dense">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="planar_pm">
      <joint type="hinge" axis="0 0 1"/>
      <geom contype="0" conaffinity="0" group="2"/>
      <site group="3" rgba="0.9 0.1 0.1 1"/>
      <!-- Loop closure: a near-hard connect. solref at MuJoCo's 2*timestep floor (smaller is
           silently raised to it); solimp d = 0.999..0.9999 cuts the residual 100x against
           d = 0.9..0.95 (6e-8 m vs 7e-6 m, README.md). -->
      <equality solref="0.002 1" solimp="0.999 0.9999 0.001"/>
      <default class="active">
        <!-- Actuated base hinge: motor+gearbox rotor inertia, viscous and Coulomb friction.
             solreffriction/solimpfriction make MuJoCo's soft dry friction stick: creep under
             60% of break-away drops from 1.3e-4 m/s (defaults) to 1.3e-6 m/s. -->
        <joint armature="0.001" damping="0.02" frictionloss="0.05"
               solreffriction="0.002 1" solimpfriction="0.99 0.999 0.001"/>
      </default>
      <default class="passive">
        <joint armature="0" damping="0" frictionloss="0"/>
      </default>
      <default class="ee_slide">
        <joint type="slide" armature="0" damping="0" frictionloss="0"/>
      </default>
      <default class="proximal">
        <geom type="capsule" size="0.012" fromto="0 0 0 0.22 0 0" mass="0.6"
              rgba="0.25 0.4 0.75 1"/>
      </default>
      <default class="distal">
        <geom type="capsule" size="0.01" fromto="0 0 0 0.22 0 0" mass="0.5"
              rgba="0.4 0.65 0.85 1"/>
      </default>
      <default class="ee">
        <geom type="sphere" size="0.02" mass="0.1" rgba="0.95 0.6 0.1 1"/>
      </default>
      <default class="tip">
        <site type="sphere" size="0.004"/>
      </default>
      <default class="base">
        <site type="cylinder" size="0.02 0.01" rgba="0.3 0.3 0.3 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Base hinges A_i at the vertices of an equilateral triangle, circumradius 0.28 m.
         Each body frame is the home pose and each hinge ref equals its home angle, so qpos is
         the absolute proximal angle (active_i), the relative elbow angle (passive_i) and the
         absolute end-effector position (ee_x, ee_y); qpos0 = home, loop closed. -->
    <site name="base_1" class="base" pos="-0.242487113059643 -0.14 0"/>
    <site name="base_2" class="base" pos="0.242487113059643 -0.14 0"/>
    <site name="base_3" class="base" pos="0 0.28 0"/>
    <body name="chain_1_proximal" childclass="planar_pm" pos="-0.242487113059643 -0.14 0"
          euler="0 0 1.4046201016077">
      <joint name="active_1" class="active" ref="1.4046201016077"/>
      <geom name="chain_1_proximal" class="proximal"/>
      <body name="chain_1_distal" pos="0.22 0 0" euler="0 0 -1.76204265201879">
        <joint name="passive_1" class="passive" ref="-1.76204265201879"/>
        <geom name="chain_1_distal" class="distal"/>
        <site name="tip_1" class="tip" pos="0.22 0 0"/>
      </body>
    </body>
    <body name="chain_2_proximal" childclass="planar_pm" pos="0.242487113059643 -0.14 0"
          euler="0 0 -2.7841701031787">
      <joint name="active_2" class="active" ref="-2.7841701031787"/>
      <geom name="chain_2_proximal" class="proximal"/>
      <body name="chain_2_distal" pos="0.22 0 0" euler="0 0 -1.76204265201879">
        <joint name="passive_2" class="passive" ref="-1.76204265201879"/>
        <geom name="chain_2_distal" class="distal"/>
        <site name="tip_2" class="tip" pos="0.22 0 0"/>
      </body>
    </body>
    <body name="chain_3_proximal" childclass="planar_pm" pos="0 0.28 0"
          euler="0 0 -0.6897750007855">
      <joint name="active_3" class="active" ref="-0.6897750007855"/>
      <geom name="chain_3_proximal" class="proximal"/>
      <body name="chain_3_distal" pos="0.22 0 0" euler="0 0 -1.76204265201879">
        <joint name="passive_3" class="passive" ref="-1.76204265201879"/>
        <geom name="chain_3_distal" class="distal"/>
        <site name="tip_3" class="tip" pos="0.22 0 0"/>
      </body>
    </body>
    <!-- End effector C: its own body on x/y slides, tied to every chain tip by a connect. -->
    <body name="end_effector" childclass="planar_pm">
      <joint name="ee_x" class="ee_slide" axis="1 0 0"/>
      <joint name="ee_y" class="ee_slide" axis="0 1 0"/>
      <geom name="end_effector" class="ee"/>
      <site name="ee" class="tip"/>
    </body>
  </worldbody>

  <equality>
    <connect name="loop_1" class="planar_pm" site1="tip_1" site2="ee"/>
    <connect name="loop_2" class="planar_pm" site1="tip_2" site2="ee"/>
    <connect name="loop_3" class="planar_pm" site1="tip_3" site2="ee"/>
  </equality>

  <actuator>
    <!-- Direct-drive torque motors, gear 1, ctrl unlimited (saturation is the controller's
         business: a clamp here would silently break tau -> J^T tau). -->
    <motor name="motor_1" joint="active_1" gear="1"/>
    <motor name="motor_2" joint="active_2" gear="1"/>
    <motor name="motor_3" joint="active_3" gear="1"/>
  </actuator>

  <keyframe>
    <!-- End effector at the triangle centre, elbow branch "left" on every chain; cond(J) = 1. -->
    <key name="home"
         qpos="1.4046201016077 -1.76204265201879 -2.7841701031787 -1.76204265201879
               -0.6897750007855 -1.76204265201879 0 0"/>
  </keyframe>
</mujoco>
