out_dir: ${out_dir}/models   # the run goes to <out_dir>/<agent.name>-seed<seed>
device: cpu               # cpu | cuda | auto (cuda for agent=ddpg_paper on a GPU machine)
n_envs: 64                # envs stepped together: > 1 uses the batched FIPWCVecEnv (fipwc_cli/train/vecenv.py)
eval_freq: 100000         # transitions between evaluations on fixed seeds (validation seed below)
eval_runs: 200            # MC runs per evaluation (batch engine, all disturbances on)
eval_seed: 10000          # evaluation seed, disjoint from training episodes and from `fipwc mc`
checkpoint_freq: 1000000  # transitions between checkpoints (model + replay buffer); one is also written at the end
keep_checkpoints: 2       # the newest checkpoints kept (older ones are removed)
resume: false             # continue from the last checkpoint in the run folder
overwrite: false          # replace an existing run of the same agent and seed (otherwise it is refused)
progress: true
tensorboard: true
torch_threads: 1          # small nets train fastest on 1 thread (2 threads spin-wait); 0: torch's default
