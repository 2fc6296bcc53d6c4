# Causal discovery as the paper writes it: crucial steps ranked by the attention score D, the tree's
# edges in attention order only, no rule that reads failed episodes, depth by the shortest route to the goal,
# the Transformer trained for every one of tf_epochs with nn.Transformer's dropout on its attention weights
# too, and Phase 2's prediction for a step with no visible parent learned like any other
# (empty_parents: learned), on steps (o, a) as the paper writes them (step_input: observation)
defaults:
  - default
  - _self_
score: attention
step_input: observation
attention_order: true
reduce_shortcuts: false
min_contrast: null
min_contrast_z: null
contrast_context: false
support_order_tol: null
support_alternatives: false
min_precedence: null
min_precedence_z: null
explain_away: null
tf_stop_tol: null
tf_attn_dropout: null
empty_parents: learned
