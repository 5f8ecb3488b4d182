# Written by `fipwc tune pd` (fipwc_cli/tune/) on 2026-12-15 11:28 UTC: the best trial (131) of study 'pd' in sqlite:///outputs/tune/pd.db.
# Objective: mean reward over paper, no_zdot = -492.584 on 200 runs of tuning seed 1000 (disjoint from evaluation seed 0); search space conf/tune/pd.yaml.
# Scenario: disturbance paper, F_max 20 N, dt 0.01 s, 10 s episodes. Rerunning the tune overwrites this file.
defaults:
  - pd_schema  # its keys and types: fipwc_cli/controllers/registry.py
  - _self_
name: pd
label: pd_tuned
gains:
  kp_phi: -1.0355967840278413
  kd_phi: -0.044382333734003215
  kp_theta: -0.4356125266590216
  kd_theta: 0.10516310658938935
  kp_z: 0.04792682646366633
  kd_z: -0.6347367889255136
