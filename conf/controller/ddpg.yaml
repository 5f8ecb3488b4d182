# The shipped DDPG policy (fipwc_cli/policies/ddpg/), trained with `fipwc train agent=ddpg`.
name: policy
label: ddpg
path: shipped:ddpg
device: cpu
