"""Skill trees from files: YAML (ours) or BehaviorTree.CPP XML (Groot2), to the same py_trees
tree (:mod:`.yaml_tree`, :mod:`.xml_tree`, both checked and built by :mod:`.build`, their
subtrees expanded as :mod:`.subtrees` says)."""

from skills.trees.check import node_types
from skills.trees.phases import NO_VERDICT, has_verdict, motion_phases, structure
from skills.trees.xml_tree import load_xml_tree
from skills.trees.yaml_tree import load_tree

__all__ = [
    "NO_VERDICT",
    "has_verdict",
    "load_tree",
    "load_xml_tree",
    "motion_phases",
    "node_types",
    "structure",
]
