<!-- NerveNet's centipede with 8 legs, written by ganglion's generator
     (common/src/robot/centipede_gen.rs), which follows NerveNet's
     environments/centipede_generator.py. -->
<mujoco model="centipede_8">
  <compiler angle="degree" coordinate="local" inertiafromgeom="true"/>
  <option integrator="RK4" timestep="0.01"/>

  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="0" condim="3" density="25.0" friction="1.5 0.1 0.1" margin="0.01" rgba="0.8 0.6 0.4 1"/>
  </default>

  <worldbody>
    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" conaffinity="1" condim="3" rgba="0.8 0.9 0.8 1"/>
    <body name="torso_0" pos="0 0 0.75">
      <geom name="torsoGeom_0" type="sphere" pos="0 0 0" size="0.25" density="100"/>
      <joint name="root" type="free" pos="0 0 0" armature="0" damping="0" limited="false"/>
      <body name="legbody_0" pos="0 -0.28 0">
        <joint name="lefthip_0" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
        <geom name="legGeom_0" type="capsule" fromto="0 0 0 0 -0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
        <body name="frontFoot_0" pos="0 -0.28 0">
          <joint name="ankle_0" type="hinge" axis="1 0 0" pos="0 0 0" range="30 100"/>
          <geom name="ankleGeom_0" type="capsule" fromto="0 0 0 0 -0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
        </body>
      </body>
      <body name="legbody_1" pos="0 0.28 0">
        <joint name="righthip_1" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
        <geom name="legGeom_1" type="capsule" fromto="0 0 0 0 0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
        <body name="frontFoot_1" pos="0 0.28 0">
          <joint name="ankle_1" type="hinge" axis="-1 0 0" pos="0 0 0" range="30 100"/>
          <geom name="ankleGeom_1" type="capsule" fromto="0 0 0 0 0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
        </body>
      </body>
      <body name="torso_1" pos="0.5 0 0">
        <geom name="torsoGeom_1" type="sphere" pos="0 0 0" size="0.25" density="100"/>
        <joint name="body_1" type="hinge" axis="0 0 1" pos="-0.25 0 0" range="-20 20"/>
        <joint name="bodyupdown_1" type="hinge" axis="0 1 0" pos="-0.25 0 0" range="-10 30"/>
        <body name="legbody_2" pos="0 -0.28 0">
          <joint name="lefthip_2" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
          <geom name="legGeom_2" type="capsule" fromto="0 0 0 0 -0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
          <body name="frontFoot_2" pos="0 -0.28 0">
            <joint name="ankle_2" type="hinge" axis="1 0 0" pos="0 0 0" range="30 100"/>
            <geom name="ankleGeom_2" type="capsule" fromto="0 0 0 0 -0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
          </body>
        </body>
        <body name="legbody_3" pos="0 0.28 0">
          <joint name="righthip_3" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
          <geom name="legGeom_3" type="capsule" fromto="0 0 0 0 0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
          <body name="frontFoot_3" pos="0 0.28 0">
            <joint name="ankle_3" type="hinge" axis="-1 0 0" pos="0 0 0" range="30 100"/>
            <geom name="ankleGeom_3" type="capsule" fromto="0 0 0 0 0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
          </body>
        </body>
        <body name="torso_2" pos="0.5 0 0">
          <geom name="torsoGeom_2" type="sphere" pos="0 0 0" size="0.25" density="100"/>
          <joint name="body_2" type="hinge" axis="0 0 1" pos="-0.25 0 0" range="-20 20"/>
          <joint name="bodyupdown_2" type="hinge" axis="0 1 0" pos="-0.25 0 0" range="-10 30"/>
          <body name="legbody_4" pos="0 -0.28 0">
            <joint name="lefthip_4" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
            <geom name="legGeom_4" type="capsule" fromto="0 0 0 0 -0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
            <body name="frontFoot_4" pos="0 -0.28 0">
              <joint name="ankle_4" type="hinge" axis="1 0 0" pos="0 0 0" range="30 100"/>
              <geom name="ankleGeom_4" type="capsule" fromto="0 0 0 0 -0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
            </body>
          </body>
          <body name="legbody_5" pos="0 0.28 0">
            <joint name="righthip_5" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
            <geom name="legGeom_5" type="capsule" fromto="0 0 0 0 0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
            <body name="frontFoot_5" pos="0 0.28 0">
              <joint name="ankle_5" type="hinge" axis="-1 0 0" pos="0 0 0" range="30 100"/>
              <geom name="ankleGeom_5" type="capsule" fromto="0 0 0 0 0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
            </body>
          </body>
          <body name="torso_3" pos="0.5 0 0">
            <geom name="torsoGeom_3" type="sphere" pos="0 0 0" size="0.25" density="100"/>
            <joint name="body_3" type="hinge" axis="0 0 1" pos="-0.25 0 0" range="-20 20"/>
            <joint name="bodyupdown_3" type="hinge" axis="0 1 0" pos="-0.25 0 0" range="-10 30"/>
            <body name="legbody_6" pos="0 -0.28 0">
              <joint name="lefthip_6" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
              <geom name="legGeom_6" type="capsule" fromto="0 0 0 0 -0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
              <body name="frontFoot_6" pos="0 -0.28 0">
                <joint name="ankle_6" type="hinge" axis="1 0 0" pos="0 0 0" range="30 100"/>
                <geom name="ankleGeom_6" type="capsule" fromto="0 0 0 0 -0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
              </body>
            </body>
            <body name="legbody_7" pos="0 0.28 0">
              <joint name="righthip_7" type="hinge" axis="0 0 1" pos="0 0 0" range="-40 40"/>
              <geom name="legGeom_7" type="capsule" fromto="0 0 0 0 0.28 0" size="0.08" rgba=".08 .5 .3 1"/>
              <body name="frontFoot_7" pos="0 0.28 0">
                <joint name="ankle_7" type="hinge" axis="-1 0 0" pos="0 0 0" range="30 100"/>
                <geom name="ankleGeom_7" type="capsule" fromto="0 0 0 0 0.6 0" size="0.08" rgba=".08 .5 .3 1"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor joint="lefthip_0" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_0" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="righthip_1" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_1" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="lefthip_2" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_2" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="righthip_3" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_3" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="body_1" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="bodyupdown_1" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="lefthip_4" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_4" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="righthip_5" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_5" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="body_2" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="bodyupdown_2" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="lefthip_6" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_6" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="righthip_7" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="ankle_7" gear="150" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="body_3" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="bodyupdown_3" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
