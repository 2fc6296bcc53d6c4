# Steps as what the action changed: o_{t+1} - o_t with the action, matched exactly, so one act seen
# from different places (a key picked up in any cell of MiniGrid's egocentric view) is one step
# (docs/design.md, "Steps")
defaults:
  - default
  - _self_
step_input: delta
mode: exact
