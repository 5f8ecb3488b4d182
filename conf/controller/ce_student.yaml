# The CE planner distilled into networks (fipwc_cli/controllers/ce_student.py): the planner's observers, plant
# choice and handover, and in place of its iLQR the mean of three MLPs' forces, F = 20 N · mean tanh(net_i(f)).
# Trained by DAgger with d_ż on tuning seeds 1000-1005 (docs/experiments/distil_anchor.py, rounds 8-10), selected on
# validation seed 10000; never trained or tuned on seed 0. About 60 ms of CPU a run (docs/controllers/ce_student.md).
defaults:
  - ce_student_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: ce_student
label: null              # name in results; null: ce_student
path: null               # a student .npz (docs/experiments/distil_ce.py export); null: the shipped one
