r"""A textbook PD for the inverted pendulum (``controller=pd_textbook``): pole placement on the nominal linearisation.

Method (``python -m fipwc_cli.controllers.textbook`` prints the gains as YAML):

1. Linearise the nominal plant about the upright, ``ẋ = A x + B F`` (:func:`fipwc_cli.model.linearize.linearize`),
   ``x = [z, ż, φ, φ̇, θ, θ̇]``. Its poles are about −66.14 (cart friction), −0.2185 ± 19.86j and
   −0.0933 ± 7.697j (the two lightly damped pendulum modes, ζ ≈ 0.011 and 0.012) and 0 (cart position).
2. Choose the closed-loop poles by the textbook rule "keep each mode's natural frequency, raise its damping
   to ζ = 0.7" (about 5 % overshoot): a complex pair ``λ`` becomes ``ω_n (−ζ ± j √(1 − ζ²))`` with
   ``ω_n = |λ|``; a real non-zero pole is kept; the cart-position pole at 0 moves to −1 rad/s (a slow
   return of the cart to the origin).
3. Place them with full state feedback ``u = −K x`` (python-control ``place``) and write ``G = −K`` as the
   six PD gains of :class:`~fipwc_cli.controllers.linear.PDGains`:
   ``F = kp_φ φ + kd_φ φ̇ + kp_θ θ + kd_θ θ̇ + kp_z z + kd_z ż`` [N; rad, rad/s, m, m/s].

The design uses the nominal plant only; it knows nothing of the parameter spread, the disturbances, the
force limit or the paper's numbers. It pushes towards the lean (kp_φ ≈ +82 N/rad), as a textbook inverted
pendulum controller does.
"""

from __future__ import annotations

import argparse

import numpy as np

from fipwc_cli.controllers.linear import PDGains
from fipwc_cli.model.linearize import linearize
from fipwc_cli.model.params import PlantParams

ZETA = 0.7
"""Damping ratio given to each oscillatory mode."""
CART_POLE = -1.0
"""Closed-loop pole [rad/s] that replaces the cart-position integrator (open-loop pole 0)."""


def target_poles(A: np.ndarray, zeta: float = ZETA, cart_pole: float = CART_POLE) -> np.ndarray:
    """The desired closed-loop poles for the open-loop matrix ``A`` (method step 2)."""
    out = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1e-9:
            out.append(complex(cart_pole))
        elif abs(lam.imag) < 1e-9:
            out.append(complex(lam.real))
        elif lam.imag > 0:
            wn = abs(lam)
            s = wn * np.sqrt(1.0 - zeta * zeta)
            out += [complex(-zeta * wn, s), complex(-zeta * wn, -s)]
    return np.array(sorted(out, key=lambda c: (c.real, c.imag)))


def design(plant: PlantParams | None = None, zeta: float = ZETA, cart_pole: float = CART_POLE
           ) -> tuple[PDGains, np.ndarray]:
    """``(gains, closed-loop poles)`` of the pole-placement PD on ``plant`` (nominal by default)."""
    import control

    if not (0.0 < zeta < 1.0):
        raise ValueError(f"zeta must be in (0, 1), got {zeta}")
    if not cart_pole < 0:
        raise ValueError(f"cart_pole must be negative (rad/s), got {cart_pole}")
    A, B = linearize(plant or PlantParams())
    K = np.asarray(control.place(A, B, target_poles(A, zeta, cart_pole))).reshape(6)
    G = -K  # F = G x, state order z, ż, φ, φ̇, θ, θ̇
    gains = PDGains(kp_z=G[0], kd_z=G[1], kp_phi=G[2], kd_phi=G[3], kp_theta=G[4], kd_theta=G[5])
    poles = np.linalg.eigvals(A - B @ K.reshape(1, 6))
    return gains, np.array(sorted(poles, key=lambda c: (c.real, c.imag)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--zeta", type=float, default=ZETA, help="damping ratio of each oscillatory mode")
    ap.add_argument("--cart-pole", type=float, default=CART_POLE, help="pole replacing the cart integrator [rad/s]")
    a = ap.parse_args()
    g, poles = design(zeta=a.zeta, cart_pole=a.cart_pole)
    print("closed-loop poles: " + ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in poles))
    print("conf/controller/pd_textbook.yaml gains:")
    for k, v in g.__dict__.items():
        print(f"  {k}: {v:.5g}")


if __name__ == "__main__":
    main()
