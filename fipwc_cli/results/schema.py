"""The per-run results schema (one Parquet row per Monte Carlo run).

| column            | type    | unit  | meaning                                                     |
|-------------------|---------|-------|-------------------------------------------------------------|
| study             | string  |       | study id (controller, scenario and config hash)             |
| controller        | string  |       | controller label: zero, pd, lqr, or a policy's label (ddpg)  |
| scenario          | string  |       | disturbance preset, + each non-default interpretation         |
| run               | int64   |       | run index i within the study                                 |
| seed              | int64   |       | study seed s; run i draws from the stream (s, i)              |
| k1, k2            | float64 | N/m   | sampled spring stiffnesses                                   |
| b1, b2, b3        | float64 | N·s/m | sampled damping coefficients                                 |
| open_loop_stable  | bool    |       | linearisation of this run's plant has no unstable pole       |
| reward            | float64 |       | episode reward Σ r_k (the paper's eq. 12 and divergence rule) |
| steps             | int64   |       | steps simulated (= 1000 unless diverged)                     |
| diverged          | bool    |       | a state left ±1e9 or went non-finite                         |
| max_abs_phi_deg   | float64 | deg   | largest abs(φ) before any divergence                          |
| max_abs_theta_deg | float64 | deg   | largest abs(θ) before any divergence                          |
| max_abs_z         | float64 | m     | largest abs(z) before any divergence                          |
| rms_force         | float64 | N     | RMS of the applied (saturated) force                         |
| max_abs_force     | float64 | N     | largest abs(F) applied                                        |
| saturated_frac    | float64 |       | share of steps where the requested force hit F_max           |
| solver_failures   | int64   |       | solves an optimiser (MPC, the bound) handed to its fallback    |
| solver_status     | int64   |       | IPOPT's code: the bound's kept solve; MPC's last failure or 0  |
| solver_iterations | int64   |       | IPOPT iterations, summed over the run's solves                 |
| solve_time_s      | float64 | s     | wall-clock time of the run's solves (a clock: WALL_CLOCK)      |

The solver columns are 0 for a controller that solves nothing. IPOPT's codes: 0 solved, 1 solved to an acceptable
level, 2 infeasible, −1 iteration limit, −2 restoration failed, …; −999 an exception or a status IPOPT has no code
for. Every column but those in :data:`WALL_CLOCK` is reproducible bit for bit: the same study computed anywhere
(another process, shard, Ray task) gives the same values.
"""

from __future__ import annotations

import pyarrow as pa

SCHEMA = pa.schema([
    ("study", pa.string()), ("controller", pa.string()), ("scenario", pa.string()),
    ("run", pa.int64()), ("seed", pa.int64()),
    ("k1", pa.float64()), ("k2", pa.float64()), ("b1", pa.float64()), ("b2", pa.float64()),
    ("b3", pa.float64()), ("open_loop_stable", pa.bool_()),
    ("reward", pa.float64()), ("steps", pa.int64()), ("diverged", pa.bool_()),
    ("max_abs_phi_deg", pa.float64()), ("max_abs_theta_deg", pa.float64()), ("max_abs_z", pa.float64()),
    ("rms_force", pa.float64()), ("max_abs_force", pa.float64()), ("saturated_frac", pa.float64()),
    ("solver_failures", pa.int64()), ("solver_status", pa.int64()), ("solver_iterations", pa.int64()),
    ("solve_time_s", pa.float64()),
])

COLUMNS = SCHEMA.names

WALL_CLOCK = ("solve_time_s",)
"""The columns measured by a clock, which differ between two computations of the same study (0 for every
controller that solves nothing); compare studies on :data:`REPRODUCIBLE`."""

REPRODUCIBLE = [c for c in COLUMNS if c not in WALL_CLOCK]
"""The columns that the same study gives bit for bit wherever it is computed."""
