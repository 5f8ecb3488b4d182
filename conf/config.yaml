# Root config of fipwc. Every key is checked against the schemas in fipwc_cli/config.py:
# an unknown key or a wrong type fails at start-up.
defaults:
  - base_config
  - plant: paper
  - disturbance: paper
  - uncertainty: paper
  - sim: paper
  - controller: pd
  - mc: default
  - agent: ddpg
  - train: default
  - compare: default
  - _self_

seed: 0  # study seed: run i of the study draws its plant and gusts from (seed, i)
threads: null  # threads per job (torch, numba, BLAS); null: cores // parallel jobs

hydra:
  run:
    dir: outputs/${hydra.job.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/multirun/${hydra.job.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [mc.resume, mc.progress, hydra.job.name]
