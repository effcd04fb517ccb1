<!-- ddg built-in hand "dlr2": a DLR/HIT-II-like right hand built from primitive geoms.
     Root body "palm" is the WRIST frame of the waypoint vector: origin at the wrist (centre of the
     palm's base), +z from the wrist towards the middle fingertip, +x the palm normal (the side the
     fingers close towards), +y towards the thumb. Each finger: ABD (about x) and IN (about y) at
     the knuckle, then OUT and TIP (about y); positive flexion curls towards +x. The thumb is
     opposable: mounted at the palm's base on the thumb side, just in front of the palm face; at
     its lower limits it points straight out of the palm (+x, 5 degrees towards -y); its flexion
     axis is about -y, so closing swings it up towards the fingers and its tip meets the curled
     forefinger's pad in front of the palm (a pinch at x ~ 0.08 m, z ~ 0.1 m). -->
<mujoco model="dlr2">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="dlr2">
      <joint type="hinge" damping="0.1" armature="0.002" limited="true"/>
      <geom friction="1.0 0.005 0.0001" condim="3" rgba="0.55 0.57 0.62 1"/>
      <default class="phalanx">
        <geom type="capsule" condim="4" rgba="0.35 0.37 0.42 1"/>
      </default>
      <default class="pad">
        <geom type="capsule" condim="4" friction="1.0 0.01 0.0002" rgba="0.15 0.15 0.17 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="palm" childclass="dlr2">
      <geom name="palm" type="box" pos="0 0 0.05" size="0.015 0.0475 0.05" mass="0.45"/>
      <geom name="forearm" type="cylinder" pos="0 0 -0.03" size="0.03 0.03" mass="0.25" rgba="0.4 0.42 0.48 1"/>
      <body name="thumb_proximal" pos="0.022 0.04 0.022" xyaxes="0.2588 0 0.9659 -0.0842 -0.9962 0.0226">
        <joint name="thumb_ABD" axis="1 0 0" range="-0.2618 0.2618"/>
        <joint name="thumb_IN" axis="0 1 0" range="0.0873 1.5708"/>
        <geom name="thumb_proximal" class="phalanx" fromto="0 0 0 0 0 0.055" size="0.0105" mass="0.06"/>
        <body name="thumb_middle" pos="0 0 0.055">
          <joint name="thumb_OUT" axis="0 1 0" range="0.0873 1.4835"/>
          <geom name="thumb_middle" class="phalanx" fromto="0 0 0 0 0 0.025" size="0.0100" mass="0.03"/>
          <body name="thumb_distal" pos="0 0 0.025">
            <joint name="thumb_TIP" axis="0 1 0" range="0.0873 1.4835"/>
            <geom name="thumb_distal" class="pad" fromto="0 0 0 0 0 0.0165" size="0.0095" mass="0.02"/>
          </body>
        </body>
      </body>
      <body name="fore_proximal" pos="0 0.0335 0.1">
        <joint name="fore_ABD" axis="1 0 0" range="-0.2618 0.2618"/>
        <joint name="fore_IN" axis="0 1 0" range="0.0873 1.5708"/>
        <geom name="fore_proximal" class="phalanx" fromto="0 0 0 0 0 0.055" size="0.0105" mass="0.06"/>
        <body name="fore_middle" pos="0 0 0.055">
          <joint name="fore_OUT" axis="0 1 0" range="0.0873 1.4835"/>
          <geom name="fore_middle" class="phalanx" fromto="0 0 0 0 0 0.025" size="0.0100" mass="0.03"/>
          <body name="fore_distal" pos="0 0 0.025">
            <joint name="fore_TIP" axis="0 1 0" range="0.0873 1.4835"/>
            <geom name="fore_distal" class="pad" fromto="0 0 0 0 0 0.0165" size="0.0095" mass="0.02"/>
          </body>
        </body>
      </body>
      <body name="middle_proximal" pos="0 0.0112 0.1">
        <joint name="middle_ABD" axis="1 0 0" range="-0.2618 0.2618"/>
        <joint name="middle_IN" axis="0 1 0" range="0.0873 1.5708"/>
        <geom name="middle_proximal" class="phalanx" fromto="0 0 0 0 0 0.055" size="0.0105" mass="0.06"/>
        <body name="middle_middle" pos="0 0 0.055">
          <joint name="middle_OUT" axis="0 1 0" range="0.0873 1.4835"/>
          <geom name="middle_middle" class="phalanx" fromto="0 0 0 0 0 0.025" size="0.0100" mass="0.03"/>
          <body name="middle_distal" pos="0 0 0.025">
            <joint name="middle_TIP" axis="0 1 0" range="0.0873 1.4835"/>
            <geom name="middle_distal" class="pad" fromto="0 0 0 0 0 0.0165" size="0.0095" mass="0.02"/>
          </body>
        </body>
      </body>
      <body name="ring_proximal" pos="0 -0.0112 0.1">
        <joint name="ring_ABD" axis="1 0 0" range="-0.2618 0.2618"/>
        <joint name="ring_IN" axis="0 1 0" range="0.0873 1.5708"/>
        <geom name="ring_proximal" class="phalanx" fromto="0 0 0 0 0 0.055" size="0.0105" mass="0.06"/>
        <body name="ring_middle" pos="0 0 0.055">
          <joint name="ring_OUT" axis="0 1 0" range="0.0873 1.4835"/>
          <geom name="ring_middle" class="phalanx" fromto="0 0 0 0 0 0.025" size="0.0100" mass="0.03"/>
          <body name="ring_distal" pos="0 0 0.025">
            <joint name="ring_TIP" axis="0 1 0" range="0.0873 1.4835"/>
            <geom name="ring_distal" class="pad" fromto="0 0 0 0 0 0.0165" size="0.0095" mass="0.02"/>
          </body>
        </body>
      </body>
      <body name="little_proximal" pos="0 -0.0335 0.1">
        <joint name="little_ABD" axis="1 0 0" range="-0.2618 0.2618"/>
        <joint name="little_IN" axis="0 1 0" range="0.0873 1.5708"/>
        <geom name="little_proximal" class="phalanx" fromto="0 0 0 0 0 0.055" size="0.0105" mass="0.06"/>
        <body name="little_middle" pos="0 0 0.055">
          <joint name="little_OUT" axis="0 1 0" range="0.0873 1.4835"/>
          <geom name="little_middle" class="phalanx" fromto="0 0 0 0 0 0.025" size="0.0100" mass="0.03"/>
          <body name="little_distal" pos="0 0 0.025">
            <joint name="little_TIP" axis="0 1 0" range="0.0873 1.4835"/>
            <geom name="little_distal" class="pad" fromto="0 0 0 0 0 0.0165" size="0.0095" mass="0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
