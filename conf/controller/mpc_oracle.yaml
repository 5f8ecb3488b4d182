# controller=mpc with each run's TRUE drawn plant in its prediction model: an oracle (no deployable controller
# knows k1, k2, b1, b2, b3), so its label says so in every table. The engine hands it each chunk's drawn plant
# through MPCController.bind_plant. Everything else as conf/controller/mpc.yaml.
defaults:
  - mpc
  - _self_
label: MPC (true plant, oracle)
plant: "true"          # a string: the oracle input
