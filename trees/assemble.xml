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
    <Action ID="MoveToPose"><input_port name="pose"/><input_port name="speed"/><input_port name="timeout"/></Action>
    <Action ID="PBVSRoughLocate"><input_port name="gain"/><input_port name="tolerance"/><input_port name="angle_tolerance"/><input_port name="max_steps"/><input_port name="timeout"/><output_port name="correction"/><output_port name="inliers"/></Action>
    <Action ID="MoveViaRecordedTransform"><input_port name="correction"/><input_port name="speed"/><input_port name="approach"/><input_port name="timeout"/></Action>
    <Action ID="ResidualRLFineInsert"><input_port name="correction"/><input_port name="alpha"/><input_port name="alpha_far"/><input_port name="alpha_range"/><input_port name="max_steps"/><input_port name="unclear"/><input_port name="timeout"/><output_port name="inserted"/><output_port name="depth"/><output_port name="steps"/><output_port name="presses"/><output_port name="episode_return"/></Action>
    <Action ID="Retreat"><input_port name="distance"/><input_port name="speed"/><input_port name="timeout"/></Action>
    <Action ID="InvestigativePress"><input_port name="force"/><input_port name="duration"/><input_port name="max_travel"/><output_port name="wrench"/><output_port name="reason"/><output_port name="travel"/></Action>
    <Condition ID="IsInserted"><input_port name="inserted"/><input_port name="depth"/></Condition>
    <Action ID="DirectInsert"><input_port name="correction"/><input_port name="force"/><input_port name="timeout"/><output_port name="inserted"/><output_port name="depth"/></Action>
    <Action ID="SpiralSearch"><input_port name="correction"/><input_port name="force"/><input_port name="pitch"/><input_port name="speed"/><input_port name="radius"/><input_port name="timeout"/><output_port name="inserted"/><output_port name="depth"/></Action>
    <Action ID="TeachCapture"><input_port name="view"/><output_port name="frame"/></Action>
    <Action ID="UseSlot"><input_port name="slot"/></Action>
    <Action ID="Pick"><input_port name="speed"/><input_port name="timeout"/></Action>
    <Action ID="Release"><input_port name="inserted"/><input_port name="back_off"/><input_port name="timeout"/></Action>
    <Condition ID="PocketWasEmpty"><input_port name="skip"/></Condition>
  </TreeNodesModel>
</root>
