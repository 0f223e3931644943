# Two DDR4 UDIMMs and an M.2 2280 SSD, picked from a tray and inserted into one motherboard.
# The parts and their slots are the part cells' (ram.yaml, ssd.yaml): this file says only
# where the slots are on this board, where each part waits in the tray, and how the hand
# picks. Every number is explained, with its source, in docs/cells.md ("Assemblies").
name: assembly
description: two DDR4 UDIMMs and an M.2 SSD from a tray into one ATX motherboard

board:
  size: [0.305, 0.244, 0.0016]         # m, ATX motherboard, 1.6 mm FR-4
  pose: {xyz: [0.50, 0.0, 0.05], rpy_deg: [0, 0, 0]}
  texture: assets/motherboard.png
  randomisation: {xy: 0.05, yaw_deg: 15}

slots:                      # filled in this order
  - name: dimm_a
    cell: ram.yaml
    pose: {xyz: [0.04, 0.03, 0.0080], rpy_deg: [0, 0, 90]}     # ram.yaml's slot
    pocket: dimm_a
  - name: dimm_b            # 20.3 mm from dimm_a: slots A2 and B2 of a four-slot board
    cell: ram.yaml
    pose: {xyz: [0.0603, 0.03, 0.0080], rpy_deg: [0, 0, 90]}
    pocket: dimm_b
  - name: m2                # where ssd.yaml's socket lies in the base frame
    cell: ssd.yaml
    pose: {xyz: [-0.0525, -0.0742, 0.0040], rpy_deg: [70, 0, -45]}
    pocket: m2

tray:                       # a machined rack beside the board, fixed in the cell
  pose: {xyz: [0.42, 0.27, 0.05], rpy_deg: [0, 0, 0]}
  size: [0.16, 0.18, 0.02]
  pockets:                  # each part stands on its insertion edge
    - name: dimm_a
      cell: ram.yaml
      pose: {xyz: [-0.04, 0.0, 0.0], rpy_deg: [0, 0, 90]}
      end_play: 0.0010      # m, 134.35 mm pocket for a 133.35 mm module
      clearance: 0.0005     # m, 1.77 mm gap for a 1.27 mm PCB
      depth: 0.010
    - name: dimm_b
      cell: ram.yaml
      pose: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0, 0, 90]}
      end_play: 0.0010
      clearance: 0.0005
      depth: 0.010
    - name: m2
      cell: ssd.yaml
      pose: {xyz: [0.04, 0.0, 0.0], rpy_deg: [0, 0, 90]}
      end_play: 0.0008      # m, 22.8 mm pocket for a 22 mm module
      clearance: 0.0005     # m, 1.3 mm gap for a 0.8 mm PCB
      depth: 0.010

gripper:
  force: 70.0               # N, the hand's continuous force: the grip must hold the fine insert's moments (docs/cells.md)
  fingertip: [0.08, 0.017]  # m, long fingertips: a DIMM pressed on one end must not turn in them
  speed: 0.05               # m/s
  open_width: 0.02          # m
  approach: 0.05            # m
  release_back_off: 0.03    # m
