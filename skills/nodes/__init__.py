"""The skill's behaviours, one per module; importing this registers them by class name."""

from skills.nodes.direct_insert import DirectInsert
from skills.nodes.investigative_press import InvestigativePress
from skills.nodes.is_inserted import IsInserted
from skills.nodes.move_to_pose import MoveToPose
from skills.nodes.move_via_recorded_transform import MoveViaRecordedTransform
from skills.nodes.pbvs_rough_locate import PBVSRoughLocate
from skills.nodes.residual_rl_fine_insert import ResidualRLFineInsert
from skills.nodes.retreat import Retreat
from skills.nodes.slots import Pick, PocketWasEmpty, Release, UseSlot
from skills.nodes.spiral_search import SpiralSearch
from skills.nodes.teach_capture import TeachCapture

NODE_TYPES = {
    cls.__name__: cls
    for cls in (
        TeachCapture,
        MoveToPose,
        PBVSRoughLocate,
        MoveViaRecordedTransform,
        InvestigativePress,
        ResidualRLFineInsert,
        Retreat,
        IsInserted,
        DirectInsert,
        SpiralSearch,
        UseSlot,
        Pick,
        Release,
        PocketWasEmpty,
    )
}

__all__ = ["NODE_TYPES", *NODE_TYPES]
