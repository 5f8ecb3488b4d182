# The paper's appendix values (SI units). l = L/2 is derived.
m_t: 0.019   # kg, tip mass
m_b: 0.0215  # kg, beam mass
m_c: 0.18    # kg, cart mass
L: 0.32      # m, pendulum length
k1: 2.0      # N/m, tip spring (nominal; drawn per run under uncertainty)
k2: 8.0      # N/m, midpoint spring
b1: 0.001    # N·s/m, tip damping
b2: 0.001    # N·s/m, midpoint damping
b3: 12.0     # N·s/m, cart friction
g: 9.81      # m/s²
tip_phi_gravity: false  # true adds the tip's m_t g l (1 - cos φ) term the paper's Lagrangian omits
