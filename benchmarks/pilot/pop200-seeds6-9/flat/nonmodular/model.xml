<mujoco model="table4_hinge">
  <option timestep="0.01" iterations="4" ls_iterations="4"
          solver="Newton" integrator="implicitfast"
          cone="pyramidal"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid"
          friction="1 0.005 0.0001" contype="2" conaffinity="1"/>
    
    <body name="torso" pos="0 0 0.55">
      <camera name="track" mode="trackcom" pos="-1.5 -3.5 2.0" xyaxes="0.92 -0.39 0 0.2 0.48 0.85"/>
      <freejoint name="root"/>
      <geom name="torso" type="box" size="0.5 0.3 0.05" mass="4"
            rgba="0.3 0.5 0.8 1" contype="1" conaffinity="2"/>
      <body name="LF" pos="0.5 0.3 -0.05"><joint name="LF_hip" type="hinge" axis="0 0.382683 -0.92388" damping="0.05" armature="0.01"/><geom name="LF_leg" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.04" mass="0.25" rgba="0.85 0.45 0.2 1" contype="1" conaffinity="2"/></body><body name="RF" pos="0.5 -0.3 -0.05"><joint name="RF_hip" type="hinge" axis="0 0.382683 0.92388" damping="0.05" armature="0.01"/><geom name="RF_leg" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.04" mass="0.25" rgba="0.85 0.45 0.2 1" contype="1" conaffinity="2"/></body><body name="LR" pos="-0.5 0.3 -0.05"><joint name="LR_hip" type="hinge" axis="0 0.382683 -0.92388" damping="0.05" armature="0.01"/><geom name="LR_leg" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.04" mass="0.25" rgba="0.85 0.45 0.2 1" contype="1" conaffinity="2"/></body><body name="RR" pos="-0.5 -0.3 -0.05"><joint name="RR_hip" type="hinge" axis="0 0.382683 0.92388" damping="0.05" armature="0.01"/><geom name="RR_leg" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.04" mass="0.25" rgba="0.85 0.45 0.2 1" contype="1" conaffinity="2"/></body>
    </body>
  </worldbody>
  <actuator><velocity name="LF_hip" joint="LF_hip" kv="8" ctrllimited="true" ctrlrange="-6.28319 6.28319" forcelimited="true" forcerange="-12 12"/><velocity name="RF_hip" joint="RF_hip" kv="8" ctrllimited="true" ctrlrange="-6.28319 6.28319" forcelimited="true" forcerange="-12 12"/><velocity name="LR_hip" joint="LR_hip" kv="8" ctrllimited="true" ctrlrange="-6.28319 6.28319" forcelimited="true" forcerange="-12 12"/><velocity name="RR_hip" joint="RR_hip" kv="8" ctrllimited="true" ctrlrange="-6.28319 6.28319" forcelimited="true" forcerange="-12 12"/></actuator>
</mujoco>
