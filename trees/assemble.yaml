# Fill an assembly's board: for each slot, pick its part from the tray, insert it with the
# insertion tree (trees/insert.yaml), let go. The slot is a port of one subtree used three
# times; a slot whose pocket is empty is skipped (skip_empty "false" stops the assembly there).
description: fill the board, slot by slot (pick, insert, release)
subtrees:
  insert: {file: insert.yaml}
  fill_slot:
    type: Selector
    name: fill the slot, or skip it if its pocket is empty
    children:
      - type: Sequence
        name: pick, insert, release
        children:
          - type: UseSlot
            name: use the slot
            slot: "{slot}"
          - type: Pick
            name: pick
          - type: SubTree
            id: insert
            _autoremap: true
          - type: Release
            name: release
            inserted: "{inserted}"
      - type: PocketWasEmpty
        name: skip an empty pocket
        skip: "{skip_empty}"
tree:
  type: Sequence
  name: fill the board
  children:
    - {type: SubTree, id: fill_slot, name: fill dimm_a, slot: dimm_a, skip_empty: "true"}
    - {type: SubTree, id: fill_slot, name: fill dimm_b, slot: dimm_b, skip_empty: "true"}
    - {type: SubTree, id: fill_slot, name: fill m2, slot: m2, skip_empty: "true"}
