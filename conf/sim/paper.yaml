dt: 0.01        # s, RK4 step and control period (100 Hz)
duration: 10.0  # s, 1000 steps
F_max: 20.0     # N, actuator limit, the same for every controller (the paper gives none)
reward:
  weights: [0.1, 0.5, 1.0, 1.0, 1.2, 1.0]  # on [z, ż, φ, φ̇, θ, θ̇]²
  force_weight: 0.1                          # on F²
  bound: 1.0e9                               # |x_i| beyond this (or non-finite) is divergence
  diverged_reward: -1.0e7                    # reward of the diverging step; the run ends
