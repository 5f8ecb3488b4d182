# controller=adaptive with design weights that hold the links tight: the LQR's angle weights are raised from the
# reward's (φ 1 → 10, θ 1.2 → 100). Why: a run whose tip spring k1 lies near the tip's critical stiffness
# (≈ m_t g / L = 0.58 N/m, where its upright rest loses its stiffness) or whose midpoint spring k2 lies near the
# midpoint's (≈ 1.3 N/m) has a slow, lightly damped, weakly controllable link mode. With the reward's own weights
# the LQR lets that mode random-walk under the OU disturbances (tenths of a newton, the tip drifting to 0.5 rad over
# seconds) because its linear model does not see the fall beyond it: the nearby tilted equilibrium at which the
# link falls over costs 60-360 per run. Chosen on tuning seed 1000 (2,000 runs, a 3 x 3 grid of the two weights),
# checked on seeds 1001 and 1002; evaluation seed 0 was not used (docs/controllers/adaptive.md, "Holding the
# near-critical links"). Everything else as conf/controller/adaptive.yaml.
defaults:
  - adaptive
  - _self_
label: adaptive_tight
Q: [0.1, 0.5, 10.0, 1.0, 100.0, 1.0]   # LQR state weights on [z, ż, φ, φ̇, θ, θ̇] (1/m², s²/m², 1/rad², s²/rad², ...)
