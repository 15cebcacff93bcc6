<!--
  High-speed linear axis driven by two pneumatic muscles through a rocker (the pam-axis plant).

  World frame: x = the paper's z (carriage direction), z = the paper's y (up), hinge axis +y, rocker pivot at
  the origin. phi (joint rocker_hinge) is measured from the plumb line; phi > 0 moves the carriage to +x.
  The numbers below are the nominal parameter set (twin/params.py); twin/model/builder.py overwrites every physical
  number from a PlantParameters instance, so this file is the nominal plant and a viewer-ready model.
  Units: SI (m, kg, s, N, Pa).
-->
<mujoco model="pam_axis">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- 0.5 ms plant step: see mjcf/README.md for the accuracy and cost figures behind it. -->
  <option timestep="0.0005" integrator="Euler" gravity="0 0 -9.81">
    <!-- No silent reset on a diverging state: the twin raises an error that names the sim time instead.
         No collision stage: the axis has no contacts (every geom is visual only, see below); no constraint
         island search: its one constraint, the closed chain, couples every dof (bit-identical results). -->
    <flag autoreset="disable" contact="disable" island="disable"/>
  </option>

  <default>
    <!-- The axis has no contacts (the carriage runs on guideways, the end stops are checked by the twin):
         every geom is visual only. -->
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="frame">
        <geom rgba="0.35 0.37 0.40 1"/>
      </default>
      <default class="rocker">
        <geom rgba="0.80 0.55 0.20 1"/>
      </default>
      <default class="carriage">
        <geom rgba="0.20 0.45 0.75 1"/>
      </default>
      <default class="rail">
        <geom rgba="0.60 0.62 0.65 1"/>
      </default>
    </default>
    <default class="mount">
      <site size="0.012" rgba="0.9 0.1 0.1 1" group="3"/>
    </default>
    <default class="muscle">
      <!-- DMSP-20: 20 mm inner diameter, drawn as a 12 mm tendon radius. -->
      <tendon width="0.012" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>

  <worldbody>
    <!-- Machine frame: base plate, pivot bracket and the two posts that carry the frame-side muscle mounts. -->
    <body name="base">
      <geom class="frame" name="base_plate" type="box" size="0.85 0.12 0.015" pos="0 0 -0.085"/>
      <geom class="frame" name="pivot_bracket" type="box" size="0.03 0.05 0.035" pos="0 0 -0.035"/>
      <geom class="frame" name="pivot_axle" type="cylinder" size="0.012 0.06" quat="0.7071068 0.7071068 0 0"/>
      <!-- Posts at x = +-a, up to the mount height l_A = 0.14 m. -->
      <geom class="frame" name="post_left" type="box" size="0.02 0.04 0.1125" pos="0.80 0 0.0275"/>
      <geom class="frame" name="post_right" type="box" size="0.02 0.04 0.1125" pos="-0.80 0 0.0275"/>
      <!-- Frame-side muscle mounts (x = +-a, z = l_A), a = b + l_M (1 - kappa_0) = 0.78 m. -->
      <site class="mount" name="mount_frame_left" pos="0.78 0 0.14"/>
      <site class="mount" name="mount_frame_right" pos="-0.78 0 0.14"/>
      <!-- Columns carrying the guideways at height l. -->
      <geom class="frame" name="column_left" type="box" size="0.02 0.02 0.43" pos="0.60 0.18 0.36"/>
      <geom class="frame" name="column_right" type="box" size="0.02 0.02 0.43" pos="-0.60 0.18 0.36"/>
    </body>

    <!-- Two guideways with roller bearing units, at height l = 0.75 m, one each side of the rocker plane. -->
    <body name="guideway_front" pos="0 0.09 0.79">
      <geom class="rail" name="rail_front" type="box" size="0.62 0.012 0.012"/>
    </body>
    <body name="guideway_back" pos="0 -0.09 0.79">
      <geom class="rail" name="rail_back" type="box" size="0.62 0.012 0.012"/>
    </body>

    <!-- Carriage: slides along world x at height l; its head bearing point is the body origin. -->
    <body name="carriage" pos="0 0 0.75">
      <joint name="carriage_slide" type="slide" axis="1 0 0" damping="20"/>
      <!-- m_C = 18 kg (paper), less the 0.5 kg head bearing unit that rides on the rocker (head_slider) and moves
           with the carriage. Rotational inertia is irrelevant (no rotational dof) but must be physical. -->
      <inertial pos="0 0 0.04" mass="17.5" diaginertia="0.06 0.04 0.08"/>
      <geom class="carriage" name="carriage_plate" type="box" size="0.09 0.11 0.015" pos="0 0 0.055"/>
      <geom class="carriage" name="bearing_block" type="box" size="0.035 0.03 0.02" pos="0 0 0.02"/>
    </body>

    <!-- Rocker: hinge at the origin; mass m_R = 3 kg with its centre of gravity at s_R = l / 2; inertia about
         the COM = J_R - m_R (l / 2)^2 = 0.75 - 3 * 0.375^2 = 0.328 kg m^2. -->
    <body name="rocker">
      <joint name="rocker_hinge" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0.375" mass="3" diaginertia="0.328125 0.328125 0.00328125"/>
      <!-- Reaches past the head bearing at the end stops: sqrt(l^2 + 0.4^2) + 0.05 = 0.90 m. -->
      <geom class="rocker" name="rocker_profile" type="box" size="0.02 0.02 0.45" pos="0 0 0.45"/>
      <!-- Rocker-side muscle mounts (local x = +-b, z = l_A). -->
      <site class="mount" name="mount_rocker_left" pos="0.06 0 0.14"/>
      <site class="mount" name="mount_rocker_right" pos="-0.06 0 0.14"/>

      <!-- Lateral connecting rods, lumped mass m_A = 1 kg at l_A (welded to the rocker: no joint). A point mass:
           its own rotational inertia is negligible (1e-7 kg m^2). -->
      <body name="connecting_rods" pos="0 0 0.14">
        <inertial pos="0 0 0" mass="1" diaginertia="1e-7 1e-7 1e-7"/>
        <geom class="rocker" name="rod_bar" type="box" size="0.07 0.03 0.012"/>
      </body>

      <!-- Head bearing unit: slides along the rocker axis (q = 0 at distance l) and is held by the chain at
           (l tan(phi), l), i.e. it moves exactly with the carriage: its 0.5 kg are part of m_C. Its rotational
           inertia is negligible (1e-7 kg m^2). -->
      <body name="head_slider" pos="0 0 0.75">
        <joint name="head_slide" type="slide" axis="0 0 1"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="1e-7 1e-7 1e-7"/>
        <site name="head_bearing" size="0.01" rgba="0.1 0.8 0.1 1"/>
        <geom class="rocker" name="slider_sleeve" type="box" size="0.03 0.035 0.05"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- The closed kinematic chain: the head bearing point coincides with the carriage origin. Stiff and nearly
         hard (solref time constant = 2 plant steps, impedance 0.9999): chain error of a few um at the task's
         accelerations (tests/test_kinematics_twin.py). -->
    <connect name="head_bearing" body1="head_slider" body2="carriage" anchor="0 0 0"
             solref="0.001 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
  </equality>

  <tendon>
    <spatial name="muscle_left" class="muscle">
      <site site="mount_frame_left"/>
      <site site="mount_rocker_left"/>
    </spatial>
    <spatial name="muscle_right" class="muscle">
      <site site="mount_frame_right"/>
      <site site="mount_rocker_right"/>
    </spatial>
  </tendon>

  <actuator>
    <!-- Four activation states per muscle: valve spool position (V) and velocity (V/s), the Dahl hysteresis
         state (1; stays 0 with the default rate hysteresis), absolute muscle pressure (Pa, last: MuJoCo's
         force is gain * the last state); ctrl = commanded valve voltage, V. The
         twin's callbacks give the spool, pressure and force (twin/model/callbacks.py); force = gain * pressure
         + bias; tension only: a tendon actuator pulls with a negative force, so forcerange is (-F_max, 0). -->
    <general name="muscle_left" tendon="muscle_left" dyntype="user" actdim="4" gaintype="user" biastype="user"
             ctrlrange="0 10" forcerange="-1500 0"/>
    <general name="muscle_right" tendon="muscle_right" dyntype="user" actdim="4" gaintype="user" biastype="user"
             ctrlrange="0 10" forcerange="-1500 0"/>
  </actuator>

  <keyframe>
    <!-- At rest in the centre, both muscles at the 4 bar mean pressure, valves closed (spools at 5 V). -->
    <key name="home" qpos="0 0 0" qvel="0 0 0" act="5 0 0 4e5 5 0 0 4e5" ctrl="5 5"/>
  </keyframe>
</mujoco>
