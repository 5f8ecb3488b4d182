# rl-zoo3 hyperparameters for fipwc/FIPWC-v0 (TD3 on the env's own 6 observations and normalised action):
#   python -m rl_zoo3.train --algo td3 --env fipwc/FIPWC-v0 --gym-packages fipwc_cli \
#       --conf-file "$(python -c 'import fipwc_cli.interop as i; print(i.zoo_hyperparams("td3"))')"
# then score the run with `fipwc evaluate logs/td3/fipwc-FIPWC-v0_1 --runs 10000` (it applies the frozen
# VecNormalize statistics this file asks for). Values follow fipwc's own agent=td3 preset where the plain env
# allows (gamma per 0.01 s step instead of per 0.05 s decision; no residual, no policy inputs beyond the state).
fipwc/FIPWC-v0:
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: true                  # VecNormalize: the observation spans 1e-3 to 10 rad/s
  gamma: 0.99
  buffer_size: 1000000
  learning_starts: 20000
  batch_size: 256
  learning_rate: !!float 3e-4
  train_freq: 1
  gradient_steps: 1
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
