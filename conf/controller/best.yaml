# The best shipped learned policy (fipwc_cli/policies/best/): see its README for how it was found.
name: policy
label: best
path: shipped:best
device: cpu
