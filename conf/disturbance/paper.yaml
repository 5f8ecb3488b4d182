# Three OU processes dy = κ(μ - y)dt + σ dW, sampled every step and added to the rate state
# (the paper's appendix). sigma_is: diffusion (keras-rl's convention) | stationary_std.
# discretization: exact | euler (Euler-Maruyama).
name: paper
sigma_is: diffusion
discretization: exact
zdot:     {enabled: true, kappa: 0.01, mu: 0.0, sigma: 0.1, y0: 0.0, units: m/s}
phidot:   {enabled: true, kappa: 10.0, mu: 0.0, sigma: 1.0, y0: 0.0, units: deg/s}
thetadot: {enabled: true, kappa: 10.0, mu: 0.0, sigma: 1.0, y0: 0.0, units: deg/s}
