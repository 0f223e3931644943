"""IsInserted: the robot's own verdict on the part, from the fine insert's outputs."""

from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from skills.nodes.base import SkillNode
from skills.nodes.poses import DEPTH_ERROR


class IsInserted(SkillNode):
    """SUCCESS if the fine insert judged the part seated."""

    NEEDS = ("robot", "cell")
    MODEL = "Condition"
    MOVES_ARM = False
    INPUT_PORTS = {
        "inserted": PortInformation(
            bool, required=False, default_value=False, description="the fine insert's verdict"
        ),
        "depth": PortInformation(
            float, required=False, default_value=0.0, description="its depth estimate [m]"
        ),
    }
    OUTPUT_PORTS = {}

    def update(self) -> Status:
        """Check the flag."""
        missing = self.unwritten("inserted")
        if missing is not None:
            return self.fail(
                "no verdict to check: "
                + (
                    f"no node wrote '{missing}' (a fine insert's 'inserted' output left out of "
                    "the tree, or the key spelt otherwise there)"
                    if missing
                    else "its 'inserted' port is not wired to the fine insert's output key"
                )
                + "; the part was not judged. Check the tree: tools/run.py TREE --check"
            )
        depth = self.get_input("depth") * 1000
        if self.get_input("inserted"):
            self.feedback_message = f"seated ({depth:.1f} mm)"
            return Status.SUCCESS
        seated_from = (self.cell.slot.success_depth + DEPTH_ERROR) * 1000
        return self.fail(
            f"not seated (depth {depth:.1f} mm, seated from {seated_from:.2f} mm): check the "
            "board and the part"
        )
