# The construction task of Hayes & Scassellati (Fig. 3): three blocks on the table, a red top
# piece, a green base and a blue base. Two roles run in parallel: one agent pushes the blue
# base against the green one, the other places the red top piece across them, which it may
# only do once the bases are joined. Format: docs/task-format.md.
name: construction
description: >-
  Join the blue base to the green base, then place the red top piece across them.
root:
  id: build
  name: Build the Structure
  kind: parallel
  children:
    - id: join_bases
      name: Join the Bases
      kind: sequence
      children:
        - id: locate_blue
          name: Locate Blue Block
          kind: skill
          skill: locate_blue
        - id: push_blue
          name: Push Blue Block
          kind: skill
          skill: push_blue
        - id: rest_join
          name: Rest (after joining)
          kind: skill
          skill: rest
    - id: place_top
      name: Place the Top Piece
      kind: sequence
      children:
        - id: pickup_red
          name: Pick Up Red Block
          kind: skill
          skill: pickup_red
        - id: place_red
          name: Place Red Block
          kind: skill
          skill: place_red
          preconditions: [push_blue]
        - id: rest_place
          name: Rest (after placing)
          kind: skill
          skill: rest
