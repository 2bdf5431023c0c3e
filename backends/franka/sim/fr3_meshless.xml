<!--
  Franka Research 3 for franka-sim, without meshes (so it runs offline and small; franka-sim
  then turns its self-collision reflex off, which needs <prefix>linkN_collision geoms).
  Written for this repository from FR3's published parameters:
  - kinematics: franka_description robots/fr3/kinematics.yaml (joint origins, the same
    numbers as fastumi-sdk/models/franka_fr3.urdf; flange link8 0.107 m along link7's z);
  - joint position limits: franka_description robots/fr3/joint_limits.yaml;
  - masses, centres of mass and inertia tensors (about the centre of mass, link frames):
    franka_description robots/fr3/inertials.yaml, as carried by the FR3 URDF that
    franka-sim serves through GetRobotModel (franka_sim/models/fr3.urdf);
  - armature: FR3 reflected rotor inertias published by Franka (0.606, 0.606, 0.462, 0.462,
    0.206, 0.206, 0.206 kg m^2) rounded;
  - damping: an estimate (1 N m s/rad, 0.5 on the wrist), only there to keep the open-loop
    integration quiet; franka-sim applies its own joint controller through qfrc_applied.
  Names follow what franka-sim looks for: fr3_joint1..7, fr3_link0..7 and the flange fr3_link8.
  MuJoCo's fullinertia order is ixx iyy izz ixy ixz iyz.
-->
<mujoco model="fr3_meshless">
  <compiler angle="radian" autolimits="true"/>
  <option integrator="implicitfast" timestep="0.001"/>
  <default>
    <joint axis="0 0 1" armature="0.5" damping="1"/>
  </default>
  <worldbody>
    <body name="fr3_link0">
      <inertial pos="-0.0172 0.0004 0.0745" mass="2.3966" fullinertia="0.009 0.0115 0.0085 0 0.002 0"/>
      <body name="fr3_link1" pos="0 0 0.333">
        <inertial pos="0.0000004128 -0.0181251324 -0.0386035970" mass="2.9274653454"
          fullinertia="0.023927316485 0.022482161328 0.006350098259 0.000013317903 -0.000114047749 -0.001995032063"/>
        <joint name="fr3_joint1" range="-2.7437 2.7437" armature="0.6"/>
        <body name="fr3_link2" euler="-1.5707963267948966 0 0">
          <inertial pos="0.0031828864 -0.0743221644 0.0088146084" mass="2.9355370338"
            fullinertia="0.041938946258 0.025145148850 0.061702144729 0.000202573315 0.004077784227 -0.004225215801"/>
          <joint name="fr3_joint2" range="-1.7837 1.7837" armature="0.6"/>
          <body name="fr3_link3" pos="0 -0.316 0" euler="1.5707963267948966 0 0">
            <inertial pos="0.0407015686 -0.0048200565 -0.0289730823" mass="2.2449013699"
              fullinertia="0.024101425472 0.019740532667 0.019044494482 0.002404694559 -0.002856269270 -0.002104212684"/>
            <joint name="fr3_joint3" range="-2.9007 2.9007" armature="0.46"/>
            <body name="fr3_link4" pos="0.0825 0 0" euler="1.5707963267948966 0 0">
              <inertial pos="-0.0459100965 0.0630492960 -0.0085187868" mass="2.6155955791"
                fullinertia="0.034529983219 0.028881621933 0.041254711711 0.013225522660 0.010151429985 -0.000976283387"/>
              <joint name="fr3_joint4" range="-3.0421 -0.1518" armature="0.46"/>
              <body name="fr3_link5" pos="-0.0825 0.384 0" euler="-1.5707963267948966 0 0">
                <inertial pos="-0.0016039605 0.0292536262 -0.0972965990" mass="2.3271207594"
                  fullinertia="0.051610278464 0.047877297134 0.016423625579 -0.005715173388 -0.003567316763 0.010673985109"/>
                <joint name="fr3_joint5" range="-2.8065 2.8065" armature="0.21" damping="0.5"/>
                <body name="fr3_link6" euler="1.5707963267948966 0 0">
                  <inertial pos="0.0597131221 -0.0410294666 -0.0101692726" mass="1.8170376524"
                    fullinertia="0.005412333594 0.014058329546 0.016080817924 0.006193456360 0.001421928931 -0.001314075374"/>
                  <joint name="fr3_joint6" range="0.5445 4.5169" armature="0.21" damping="0.5"/>
                  <body name="fr3_link7" pos="0.088 0 0" euler="1.5707963267948966 0 0">
                    <inertial pos="0.0045225817 0.0086261921 -0.0161633251" mass="0.6271432862"
                      fullinertia="0.000210923892 0.000177185680 0.000059931906 -0.000024332991 0.000045644804 0.000087440702"/>
                    <joint name="fr3_joint7" range="-3.0159 3.0159" armature="0.21" damping="0.5"/>
                    <body name="fr3_link8" pos="0 0 0.107"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
