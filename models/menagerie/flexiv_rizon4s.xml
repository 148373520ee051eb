<!--
  Flexiv Rizon 4s from MuJoCo Menagerie (github.com/google-deepmind/mujoco_menagerie), file flexiv_rizon4s/flexiv_rizon4s.xml at commit 7edd71825626aa2f7a4619e7bf98b076d1771e4e.
  Licence: Apache-2.0, as that model's README in MuJoCo Menagerie states; its text is LICENSE-Apache-2.0 beside this file.
  Stripped for dynamics: every mesh geom, mesh asset, texture, material, light and camera removed,
  and the compiler's meshdir/texturedir; the force/torque sensors and their sites removed. Bodies, inertials, joints (armature, damping,
  frictionloss, ranges), primitive geoms, actuators (their force ranges are read), contacts and
  options are as published.
-->
<mujoco model="A02LS-M2">
  <compiler angle="radian" autolimits="true"/>

  <option integrator="implicitfast"/>

  <default>
    <default class="Rizon4S">
      <position inheritrange="1"/>
      <default class="joint1">
        <joint actuatorfrcrange="-123 123" armature="3.17"/>
      </default>
      <default class="joint2">
        <joint actuatorfrcrange="-64 64" armature="1.38"/>
      </default>
      <default class="joint3">
        <joint actuatorfrcrange="-39 39" armature="0.13"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="Rizon4S">
      <body name="link1" pos="0 0 0.155" quat="0 0 0 1">
        <inertial pos="0.0001 0.0035 0.15" quat="0.999632 0.0271175 0 0" mass="3.596" diaginertia="0.0274 0.0273597 0.00704028"/>
        <joint name="joint1" pos="0 0 0" axis="0 0 1" range="-2.8798 2.8798" actuatorfrcrange="-123 123"/>
        <body name="link2" pos="0 0.03 0.21">
          <inertial pos="-0.0003 0.0361 0.0998" quat="0.707105 -0.00174158 0.00174158 0.707105" mass="2.69" diaginertia="0.0239005 0.023 0.00359951"/>
          <joint name="joint2" pos="0 0 0" axis="0 1 0" range="-2.3562 2.3562" actuatorfrcrange="-123 123"/>
          <body name="link3" pos="0 0.035 0.205">
            <inertial pos="-0.0123 -0.0012 0.1366" quat="0.991949 -0.0168831 0.0724717 0.102468" mass="2.354" diaginertia="0.0145488 0.0136885 0.00376272"/>
            <joint name="joint3" pos="0 0 0" axis="0 0 1" range="-3.0543 3.0543" actuatorfrcrange="-64 64"/>
            <body name="link4" pos="-0.02 -0.03 0.19" quat="0 0 0 1">
              <inertial pos="-0.0129 0.0313 0.1034" quat="0.850968 -0.00510153 0.0639413 0.521285" mass="2.354" diaginertia="0.0186051 0.0180531 0.00274185"/>
              <joint name="joint4" pos="0 0 0" axis="0 1 0" range="-1.9548 2.7751" actuatorfrcrange="-64 64"/>
              <body name="link5" pos="-0.02 0.025 0.195" quat="0 0 0 1">
                <inertial pos="0.0003 0.0014 0.1363" quat="0.999677 0.0254195 0 0" mass="2.31" diaginertia="0.0142 0.0135254 0.00367456"/>
                <joint name="joint5" pos="0 0 0" axis="0 0 1" range="-3.0543 3.0543" actuatorfrcrange="-39 39"/>
                <body name="link6" pos="0 0.03 0.19">
                  <inertial pos="0.0202 0.0596 0.0724" quat="0.858167 0.0778802 -0.159016 0.481869" mass="2.223" diaginertia="0.0100226 0.00828177 0.00339567"/>
                  <joint name="joint6" pos="0 0 0" axis="0 1 0" range="-1.4835 4.6251" actuatorfrcrange="-39 39"/>
                  <body name="link7" pos="-0.015 0.073 0.11" quat="0.707107 0 -0.707107 0">
                    <inertial pos="0 0.0001 0.0544" mass="1.403" diaginertia="0.0032 0.0032 0.0018"/>
                    <joint name="joint7" pos="0 0 0" axis="0 0 1" range="-3.0543 3.0543" actuatorfrcrange="-39 39"/>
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
    <position name="joint1" joint="joint1" class="joint1" kp="289" kv="61"/>
    <position name="joint2" joint="joint2" class="joint1" kp="673" kv="143"/>
    <position name="joint3" joint="joint3" class="joint2" kp="224" kv="36"/>
    <position name="joint4" joint="joint4" class="joint2" kp="373" kv="59"/>
    <position name="joint5" joint="joint5" class="joint3" kp="237" kv="13"/>
    <position name="joint6" joint="joint6" class="joint3" kp="232" kv="12"/>
    <position name="joint7" joint="joint7" class="joint3" kp="186" kv="9.9"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0 1.57 0 0 0" ctrl="0 0 0 1.57 0 0 0"/>
  </keyframe>
</mujoco>
