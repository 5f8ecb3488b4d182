# `fipwc compare`: the paper's Table 1 and figures, redone. mc.runs and seed apply to every study.
controllers: [pd, ddpg, best, memory, nonlinear, adaptive, zero, lqr]   # controller presets, or LABEL@PATH for any trained SB3 policy
scenarios: [no_zdot, paper]          # disturbance presets (the paper's two Table 1 settings)
seeds: {}                            # method -> "run folders (globs), shipped:NAME": seeds.md (docs/training.md, "Several training seeds")
from_dir: null                       # re-render from Parquet studies only (a report folder or any folder of studies)
allow_mixed: false                   # refuse studies whose configs differ beyond controller and scenario
figures: true
