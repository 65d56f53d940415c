<!--
  Planar compass-gait walker (DESIGN.md conventions), loaded by walker.replay.build_model.

  World frame = slope frame: x runs down the slope in the walking direction, z along the
  slope normal; the slope lives in gravity, g (sin gamma, 0, -cos gamma), so gamma > 0 is
  downhill. The numbers below are placeholders for the reference walker (mu = beta = 0.5,
  L = 1 m, M_H = 10 kg, 3 deg): build_model overwrites every mass, length, the gravity and
  the timestep from WalkerParams and ReplayOptions (MjSpec editing), then verify_model
  checks the compiled model against them.

  Legs: leg_0 is the LEFT leg and leg_1 the RIGHT one (walker.params.LEGS order). With
  unequal legs (AsymmetricWalkerParams) each leg gets its own mass, mass position beta L,
  rod length, foot and tip site; the placeholders below are equal legs. The feet touch the
  floor together when L_S cos(theta_S) = L_N cos(theta_N) (both measured along the slope
  normal from the hip).

  Hinge axis "0 -1 0": a leg hanging from the (non-rotating) hip, rotated by q about -y,
  points along (sin q, 0, -cos q), so q is the absolute leg angle from the slope normal,
  positive with the foot ahead (downhill), exactly theta of walker.model.

  Torques: "ankle_i" acts on hinge_i (used only while leg i is the stance leg; the hip
  body cannot rotate, so the reaction goes to the world: an ankle torque against the
  ground). "hip_motor" drives the fixed tendon hip_angle = q_1 - q_0, so it is internal
  (equal and opposite on the legs). All three are affine actuators,
  force = ctrl + biasprm[1] * length + biasprm[2] * velocity, so that walker.replay can
  run a PD law inside MuJoCo's integrator (biasprm = (0, -kp, -kd)).

  Contact: feet (contype 2, conaffinity 1) touch only the floor (contype 1, conaffinity 2);
  stiff plastic contact, solref = (-stiffness, -damping) (LIBRARY-NOTES).
  Pinned variant: equality "pin_i" connects foot site i to a mocap anchor; inactive at reset.
-->
<mujoco model="compass_walker">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="1e-4" integrator="RK4" gravity="0.513413 0 -9.796556"/>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="2" rgba="0.8 0.8 0.8 1"/>
    <light name="sun" pos="0 0 5" dir="0 0 -1" directional="true"/>

    <body name="hip" pos="0 0 0">
      <joint name="hip_x" type="slide" axis="1 0 0"/>
      <joint name="hip_z" type="slide" axis="0 0 1"/>
      <!-- point mass M_H; no rotational DOF, so its inertia is never used -->
      <inertial pos="0 0 0" mass="10" diaginertia="1e-12 1e-12 1e-12"/>
      <geom name="hip_geom" type="sphere" size="0.05" contype="0" conaffinity="0" rgba="0.2 0.2 0.8 1"/>

      <!-- left leg -->
      <body name="leg_0" pos="0 0 0">
        <joint name="hinge_0" type="hinge" axis="0 -1 0"/>
        <!-- point mass m_L at beta L from the hip; tiny inertia (>= mjMINVAL) -->
        <inertial pos="0 0 -0.5" mass="5" diaginertia="1e-12 1e-12 1e-12"/>
        <geom name="rod_0" type="capsule" fromto="0 0 0 0 0 -1" size="0.01" contype="0" conaffinity="0"
              rgba="0.8 0.3 0.2 1"/>
        <!-- foot sphere: lowest point at the leg tip when the leg is vertical -->
        <geom name="foot_0" type="sphere" pos="0 0 -0.9995" size="0.0005" contype="2" conaffinity="1"
              condim="3" friction="1 0 0" solref="-1e6 -1e4" rgba="0.1 0.1 0.1 1"/>
        <site name="foot_0" pos="0 0 -1" size="0.002"/>
      </body>

      <!-- right leg -->
      <body name="leg_1" pos="0 0 0">
        <joint name="hinge_1" type="hinge" axis="0 -1 0"/>
        <inertial pos="0 0 -0.5" mass="5" diaginertia="1e-12 1e-12 1e-12"/>
        <geom name="rod_1" type="capsule" fromto="0 0 0 0 0 -1" size="0.01" contype="0" conaffinity="0"
              rgba="0.2 0.6 0.3 1"/>
        <geom name="foot_1" type="sphere" pos="0 0 -0.9995" size="0.0005" contype="2" conaffinity="1"
              condim="3" friction="1 0 0" solref="-1e6 -1e4" rgba="0.1 0.1 0.1 1"/>
        <site name="foot_1" pos="0 0 -1" size="0.002"/>
      </body>
    </body>

    <body name="anchor_0" mocap="true" pos="0 0 0">
      <site name="anchor_0" size="0.002"/>
    </body>
    <body name="anchor_1" mocap="true" pos="0 0 0">
      <site name="anchor_1" size="0.002"/>
    </body>
  </worldbody>

  <equality>
    <connect name="pin_0" site1="foot_0" site2="anchor_0" active="false" solref="-2.5e5 -1e4" solimp="0.9999 0.9999 0.001 0.5 2"/>
    <connect name="pin_1" site1="foot_1" site2="anchor_1" active="false" solref="-2.5e5 -1e4" solimp="0.9999 0.9999 0.001 0.5 2"/>
  </equality>

  <tendon>
    <fixed name="hip_angle">
      <joint joint="hinge_1" coef="1"/>
      <joint joint="hinge_0" coef="-1"/>
    </fixed>
  </tendon>

  <actuator>
    <general name="ankle_0" joint="hinge_0" gainprm="1" biastype="affine" biasprm="0 0 0"/>
    <general name="ankle_1" joint="hinge_1" gainprm="1" biastype="affine" biasprm="0 0 0"/>
    <general name="hip_motor" tendon="hip_angle" gainprm="1" biastype="affine" biasprm="0 0 0"/>
  </actuator>
</mujoco>
