<?xml version="1.0" encoding="UTF-8"?>
<!-- The same tree as assemble.yaml, for BehaviorTree.CPP tools (Groot2); tested equal to it. -->
<root BTCPP_format="4" main_tree_to_execute="fill the board">
  <include path="insert.xml"/>
  <BehaviorTree ID="fill the board">
    <Sequence name="fill the board">
      <SubTree ID="fill_slot" name="fill dimm_a" slot="dimm_a" skip_empty="true"/>
      <SubTree ID="fill_slot" name="fill dimm_b" slot="dimm_b" skip_empty="true"/>
      <SubTree ID="fill_slot" name="fill m2" slot="m2" skip_empty="true"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="fill_slot">
    <Fallback name="fill the slot, or skip it if its pocket is empty">
      <Sequence name="pick, insert, release">
        <UseSlot name="use the slot" slot="{slot}"/>
        <Pick name="pick"/>
        <SubTree ID="insert" _autoremap="true"/>
        <Release name="release" inserted="{inserted}"/>
      </Sequence>
      <PocketWasEmpty name="skip an empty pocket" skip="{skip_empty}"/>
    </Fallback>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="TeachCapture">
      <input_port name="view" type="std::string">a name for people</input_port>
      <output_port name="frame" type="skills.vision.frames.RGBDFrame">the captured frame</output_port>
    </Action>
    <Action ID="MoveToPose">
      <input_port name="pose" type="std::string">one of ('global_view', 'detailed_view', 'seated')</input_port>
      <input_port name="speed" type="double">translational speed limit [m/s] (default: the cell's; to the global view, its free-space one)</input_port>
      <input_port name="timeout" type="double" default="30.0">robot-time limit [s]</input_port>
    </Action>
    <Action ID="PBVSRoughLocate">
      <input_port name="gain" type="double" default="1.0">lambda: share of the error corrected per step</input_port>
      <input_port name="tolerance" type="double" default="0.003">translation error to stop at [m]</input_port>
      <input_port name="angle_tolerance" type="double" default="0.5">rotation error to stop at [deg]</input_port>
      <input_port name="max_steps" type="int" default="15">steps before giving up</input_port>
      <input_port name="timeout" type="double" default="60.0">robot-time limit [s]</input_port>
      <output_port name="correction" type="numpy.ndarray">4x4 board correction, base</output_port>
      <output_port name="inliers" type="int">inliers of the last fit</output_port>
    </Action>
    <Action ID="MoveViaRecordedTransform">
      <input_port name="correction" type="numpy.ndarray">board correction from PBVSRoughLocate</input_port>
      <input_port name="speed" type="double">translational speed limit to the approach pose [m/s] (default: the cell's free-space one)</input_port>
      <input_port name="approach" type="double" default="0.04">last stretch, along the insertion axis [m]</input_port>
      <input_port name="timeout" type="double" default="30.0">robot-time limit [s]</input_port>
    </Action>
    <Action ID="InvestigativePress">
      <input_port name="force" type="double">press force [N] (default: the cell's)</input_port>
      <input_port name="duration" type="double">longest press [s] (default: the cell's)</input_port>
      <input_port name="max_travel" type="double">stop after this travel [m] (default: the cell's)</input_port>
      <output_port name="wrench" type="numpy.ndarray">EE-frame wrench when it stopped</output_port>
      <output_port name="reason" type="std::string">force, travel or timeout</output_port>
      <output_port name="travel" type="double">travel along the axis [m]</output_port>
    </Action>
    <Action ID="ResidualRLFineInsert">
      <input_port name="correction" type="numpy.ndarray">board correction from PBVSRoughLocate</input_port>
      <input_port name="alpha" type="double">weight of u_RL (default: the cell's)</input_port>
      <input_port name="alpha_far" type="double">dynamic schedule: the weight of u_RL far from the slot (default: the cell's)</input_port>
      <input_port name="alpha_range" type="double">dynamic schedule: s_xy at which alpha_far applies [m] (default: the cell's)</input_port>
      <input_port name="max_steps" type="int">steps before giving up (default: the cell's eval_max_steps)</input_port>
      <input_port name="unclear" type="std::string" default="press">press (investigate) or random (a random action) when unclear</input_port>
      <input_port name="timeout" type="double" default="120.0">robot-time limit [s]</input_port>
      <output_port name="inserted" type="bool">the robot judges the part seated</output_port>
      <output_port name="depth" type="double">the robot's estimate of inserted depth [m]</output_port>
      <output_port name="steps" type="int">steps taken</output_port>
      <output_port name="presses" type="int">investigative presses made</output_port>
      <output_port name="episode_return" type="double">sum of the paper's rewards</output_port>
    </Action>
    <Action ID="Retreat">
      <input_port name="distance" type="double" default="0.01">how far to back off [m]</input_port>
      <input_port name="speed" type="double" default="0.02">speed [m/s]</input_port>
      <input_port name="timeout" type="double" default="10.0">robot-time limit [s]</input_port>
    </Action>
    <Condition ID="IsInserted">
      <input_port name="inserted" type="bool" default="false">the fine insert's verdict</input_port>
      <input_port name="depth" type="double" default="0.0">its depth estimate [m]</input_port>
    </Condition>
    <Action ID="DirectInsert">
      <input_port name="correction" type="numpy.ndarray">board correction from PBVSRoughLocate</input_port>
      <input_port name="force" type="double">press force [N] (default: the cell's)</input_port>
      <input_port name="timeout" type="double" default="10.0">robot-time limit of the push [s]</input_port>
      <output_port name="inserted" type="bool">the robot judges the part seated</output_port>
      <output_port name="depth" type="double">the robot's estimate of inserted depth [m]</output_port>
    </Action>
    <Action ID="SpiralSearch">
      <input_port name="correction" type="numpy.ndarray">board correction from PBVSRoughLocate</input_port>
      <input_port name="force" type="double" default="10.0">downward force while searching [N]</input_port>
      <input_port name="pitch" type="double" default="0.0005">distance between the spiral's turns [m]</input_port>
      <input_port name="speed" type="double" default="0.003">speed along the spiral [m/s]</input_port>
      <input_port name="radius" type="double" default="0.005">largest radius searched [m]</input_port>
      <input_port name="timeout" type="double" default="90.0">robot-time limit [s]</input_port>
      <output_port name="inserted" type="bool">the robot judges the part seated</output_port>
      <output_port name="depth" type="double">the robot's estimate of inserted depth [m]</output_port>
    </Action>
    <Action ID="UseSlot">
      <input_port name="slot" type="std::string">the assembly's slot name</input_port>
    </Action>
    <Action ID="Pick">
      <input_port name="speed" type="double">speed to above the pocket [m/s] (default: the cell's)</input_port>
      <input_port name="timeout" type="double" default="30.0">robot-time limit [s]</input_port>
    </Action>
    <Action ID="Release">
      <input_port name="inserted" type="bool" default="false">the seated verdict</input_port>
      <input_port name="back_off" type="double">distance to back off after opening [m] (default: the assembly's)</input_port>
      <input_port name="timeout" type="double" default="10.0">robot-time limit [s]</input_port>
    </Action>
    <Condition ID="PocketWasEmpty">
      <input_port name="skip" type="bool" default="true">skip a slot whose pocket is empty</input_port>
    </Condition>
  </TreeNodesModel>
</root>
