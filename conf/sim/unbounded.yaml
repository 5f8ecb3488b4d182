# The paper's action space is ℝ ("A = ℝᴺ"): no actuator limit. Everything else as sim=paper.
# F = u for every controller (no clipping, saturated_frac = 0). A trained policy keeps its own bound:
# its model file records the newtons per unit action it trained with (old models without one: 20 N).
# The Gymnasium env maps its normalised action to F = a · 20 N and does not clip a.
defaults:
  - paper
  - _self_

F_max: null     # N; null: no limit
