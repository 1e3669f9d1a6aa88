<!-- arm7: the project's own 7-DOF serial anthropomorphic arm (Panda/iiwa-like kinematics:
     spherical shoulder j1-j3, elbow j4, spherical wrist j5-j7). Primitive geoms only.
     Dimensions, masses, friction, actuators and the measured home-pose numbers: README.md. -->
<mujoco model="arm7">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>

  <!-- implicitfast: joint damping (and any velocity-dependent actuator a user adds) is
       integrated implicitly at the cost of Euler; Menagerie's default for arms. -->
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <default class="arm7">
      <!-- Dry friction made to stick: solreffriction at the 2 x timestep floor, solimpfriction
           d = 0.999..0.9999. Creep of the TCP under 50% of break-away on every joint: 3.9e-6 m/s
           against 2.0e-3 m/s with MuJoCo's defaults (README.md). -->
      <joint type="hinge" axis="0 0 1" frictionloss="0.1" solreffriction="0.004 1"
             solimpfriction="0.999 0.9999 0.001"/>
      <!-- No contacts at all from the robot: no link-link pairs, no link-floor pair. -->
      <geom contype="0" conaffinity="0" group="2" rgba="0.92 0.92 0.94 1"/>
      <site group="3" rgba="0.9 0.1 0.1 1"/>
      <!-- Each link's body mass and inertia come from its one massive capsule (uniform solid,
           inertiafromgeom); housings, flange face and tool stub are massless visuals. -->
      <default class="housing">
        <geom type="cylinder" mass="0" rgba="0.2 0.2 0.22 1"/>
      </default>
      <default class="shoulder">
        <!-- j1-j2: 87 N m (gear 100 x 0.87 N m motor), reflected rotor inertia 0.1 kg m^2 -->
        <joint armature="0.1" damping="1.0" frictionloss="0.3"/>
        <motor gear="100" ctrlrange="-0.87 0.87" ctrllimited="true"/>
      </default>
      <default class="upper">
        <!-- j3-j4: 87 N m, a smaller rotor -->
        <joint armature="0.05" damping="0.5" frictionloss="0.2"/>
        <motor gear="100" ctrlrange="-0.87 0.87" ctrllimited="true"/>
      </default>
      <default class="wrist">
        <!-- j5-j7: 12 N m (gear 50 x 0.24 N m motor) -->
        <joint armature="0.01" damping="0.1" frictionloss="0.1"/>
        <motor gear="50" ctrlrange="-0.24 0.24" ctrllimited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Every body frame sits on its joint with its link along local +z; at qpos = 0 the arm
         stands straight up. Axes z, y, z, -y, z, y, z (as the iiwa); ranges as the Panda. -->
    <body name="base" childclass="arm7">
      <geom name="base" type="cylinder" size="0.08 0.05" pos="0 0 0.05" mass="4"
            rgba="0.2 0.2 0.22 1"/>
      <body name="link1" pos="0 0 0.1">
        <joint name="joint1" class="shoulder" range="-2.8973 2.8973"/>
        <geom name="link1" type="capsule" size="0.06" fromto="0 0 0.02 0 0 0.18" mass="4"/>
        <body name="link2" pos="0 0 0.233">
          <joint name="joint2" class="shoulder" axis="0 1 0" range="-1.7628 1.7628"/>
          <geom name="link2_housing" class="housing" size="0.065 0.07" zaxis="0 1 0"/>
          <geom name="link2" type="capsule" size="0.055" fromto="0 0 0 0 0 0.175" mass="3"/>
          <body name="link3" pos="0 0 0.175">
            <joint name="joint3" class="upper" range="-2.8973 2.8973"/>
            <geom name="link3" type="capsule" size="0.05" fromto="0 0 0 0 0 0.175" mass="2.5"/>
            <body name="link4" pos="0 0 0.175">
              <joint name="joint4" class="upper" axis="0 -1 0" range="-3.0718 -0.0698"/>
              <geom name="link4_housing" class="housing" size="0.06 0.065" zaxis="0 1 0"/>
              <geom name="link4" type="capsule" size="0.05" fromto="0 0 0 0 0 0.175" mass="2"/>
              <body name="link5" pos="0 0 0.175">
                <joint name="joint5" class="wrist" range="-2.8973 2.8973"/>
                <geom name="link5" type="capsule" size="0.045" fromto="0 0 0 0 0 0.175"
                      mass="1.5"/>
                <body name="link6" pos="0 0 0.175">
                  <joint name="joint6" class="wrist" axis="0 1 0" range="-0.0175 3.7525"/>
                  <geom name="link6_housing" class="housing" size="0.05 0.055" zaxis="0 1 0"/>
                  <geom name="link6" type="capsule" size="0.04" fromto="0 0 0 0 0 0.08"
                        mass="1"/>
                  <body name="link7" pos="0 0 0.08">
                    <joint name="joint7" class="wrist" range="-2.8973 2.8973"/>
                    <geom name="link7" type="cylinder" size="0.04" fromto="0 0 0 0 0 0.04"
                          mass="0.5"/>
                    <!-- flange face at z = 0.04; a 5 cm tool stub to the TCP -->
                    <geom name="tool" class="housing" size="0.01" fromto="0 0 0.04 0 0 0.09"
                          rgba="0.95 0.6 0.1 1"/>
                    <site name="flange" pos="0 0 0.04" type="cylinder" size="0.03 0.002"/>
                    <site name="ee" pos="0 0 0.09" type="sphere" size="0.01"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Torque motors: ctrl is the motor-side torque [N m], joint torque = gear * ctrl.
         A controller writes ctrl = tau / gear (clipped at ctrlrange by MuJoCo). -->
    <motor name="motor1" class="shoulder" joint="joint1"/>
    <motor name="motor2" class="shoulder" joint="joint2"/>
    <motor name="motor3" class="upper" joint="joint3"/>
    <motor name="motor4" class="upper" joint="joint4"/>
    <motor name="motor5" class="wrist" joint="joint5"/>
    <motor name="motor6" class="wrist" joint="joint6"/>
    <motor name="motor7" class="wrist" joint="joint7"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0.3 0 -1.6 0 1.25 0.785"/>
  </keyframe>
</mujoco>
