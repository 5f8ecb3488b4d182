# The paper's "no d_ż" rows: the cart-velocity channel off, the two angular channels kept.
defaults:
  - paper
name: no_zdot
zdot: {enabled: false}
