out_dir: outputs/models   # the run goes to <out_dir>/<agent.name>-seed<seed>
device: cpu               # cpu | cuda | auto (cuda for agent=ddpg_paper on a GPU machine)
n_envs: 1                 # envs stepped together (DummyVecEnv); see README for the measurement
eval_freq: 10000          # env steps between evaluations on fixed seeds
eval_runs: 200            # MC runs per evaluation (batch engine, all disturbances on)
eval_seed: 10000          # evaluation seed, disjoint from training episodes and from `fipwc mc`
checkpoint_freq: 20000    # env steps between checkpoints (model + replay buffer)
resume: false             # continue from the last checkpoint in the run folder
progress: true
tensorboard: true
torch_threads: 1          # small nets train fastest on 1 thread (2 threads spin-wait); 0: torch's default
