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
out_dir: outputs  # every output goes under here (--out DIR): Hydra's run folders, studies/, models/

hydra:
  run:
    dir: ${out_dir}/${hydra.job.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: ${out_dir}/multirun/${hydra.job.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [mc.resume, mc.progress, hydra.job.name]
  # fipwc's log lines (progress, summaries, output paths) reach the console as plain messages and the
  # job's <name>.log with a time stamp; progress meant for the file only (a bar shows it) skips the console.
  job_logging:
    formatters:
      plain:
        format: '%(message)s'
    filters:
      file_only:
        (): fipwc_cli.logs.ConsoleFilter
    handlers:
      console:
        formatter: plain
        filters: [file_only]
