# No disturbances at all (deterministic given the plant draw).
defaults:
  - paper
name: none
zdot: {enabled: false}
phidot: {enabled: false}
thetadot: {enabled: false}
