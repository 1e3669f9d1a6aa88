<!-- The paper's reduced task-space plant (eq. 30-31): a 1 kg point mass on x/y slides,
     driven through two fixed tendons whose coefficients are the rows of
     J = [[0.5, 0.2], [0.3, 0.5]], so the actuators' generalized force is exactly J^T tau.
     The unknown -C X2 and delta X2 are NOT in this file: the simulation applies them each step
     through data.qfrc_applied (see README.md). -->
<mujoco model="paper_plant">
  <compiler angle="radian" autolimits="true"/>

  <!-- Euler: the plant is linear in X2 and has no stiff terms; with tendon damping > 0 MuJoCo's
       Euler integrates that damping implicitly. Gravity off (the paper's plant has none). -->
  <option timestep="0.001" integrator="Euler" gravity="0 0 0" jacobian="dense">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="paper_plant">
      <joint type="slide" armature="0" damping="0" frictionloss="0"/>
      <geom contype="0" conaffinity="0" group="2"/>
      <site group="3" rgba="0.9 0.1 0.1 1"/>
      <!-- "Active joint" friction J^T f_fric lives on the tendons: frictionloss = Coulomb
           [N], damping = viscous [N s/m], both along the tendon (actuator) coordinate.
           The paper gives no values: 0 for its example; raise them in a model copy. -->
      <tendon frictionloss="0" damping="0"/>
      <!-- Torque source, gear 1, unlimited ctrl and force. -->
      <motor gear="1"/>
    </default>
  </default>

  <worldbody>
    <body name="end_effector" childclass="paper_plant">
      <!-- m1 = m2 = 1 kg: one 1 kg body on two orthogonal slides gives M = I exactly. -->
      <joint name="ee_x" axis="1 0 0"/>
      <joint name="ee_y" axis="0 1 0"/>
      <geom name="end_effector" type="sphere" size="0.15" mass="1" rgba="0.95 0.6 0.1 1"/>
      <site name="ee" type="sphere" size="0.03"/>
    </body>
  </worldbody>

  <tendon>
    <!-- Tendon i length = J[i, 0] x + J[i, 1] y, so qdot_active = J X2 and qfrc = J^T tau. -->
    <fixed name="tendon_1" class="paper_plant">
      <joint joint="ee_x" coef="0.5"/>
      <joint joint="ee_y" coef="0.2"/>
    </fixed>
    <fixed name="tendon_2" class="paper_plant">
      <joint joint="ee_x" coef="0.3"/>
      <joint joint="ee_y" coef="0.5"/>
    </fixed>
  </tendon>

  <actuator>
    <motor name="motor_1" class="paper_plant" tendon="tendon_1"/>
    <motor name="motor_2" class="paper_plant" tendon="tendon_2"/>
  </actuator>

  <keyframe>
    <!-- The paper's initial state X(0) = (5, -2, 0, 0) with the target at the origin. -->
    <key name="home" qpos="0 0"/>
    <key name="paper_initial" qpos="5 -2"/>
  </keyframe>
</mujoco>
