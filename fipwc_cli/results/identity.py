"""A study's identity: the part of its config that determines its numbers, and the hash that names its folder.

A study is identified by a hash of every setting that can change its numbers (seed, runs, plant, disturbance,
uncertainty, sim, controller, and the policy file's content for ``controller=policy``); the code that computes
them is recorded per part instead (:mod:`fipwc_cli.results.code_version`). Its folder is
``<mc.studies_dir>/<controller>-<scenario>-<hash12>`` (:class:`StudySpec`), and that name is the study id that
its manifest, its Parquet files' metadata and its rows carry (:func:`fipwc_cli.results.store.study_id_problem`).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from fipwc_cli.results.atomic import sha256_file

IDENTITY_KEYS = ("seed", "plant", "disturbance", "uncertainty", "sim", "controller")
# Names that only present a config group (a preset's name): renaming a preset changes no number.
PRESENTATION_ONLY = (("disturbance", "name"), ("uncertainty", "name"))
HASH_LEN = 12


def without_presentation(ident: dict) -> dict:
    """``ident`` without its presentation-only keys (:data:`PRESENTATION_ONLY`); a new dict, ``ident`` is kept.
    Both identities use it: the Monte Carlo study's (:func:`identity`) and ``fipwc tune``'s."""
    out = dict(ident)
    for group, key in PRESENTATION_ONLY:
        if isinstance(out.get(group), dict) and key in out[group]:
            out[group] = {k: v for k, v in out[group].items() if k != key}
    return out


def valid_runs(runs) -> bool:
    """A study's ``runs``: a positive integer (a bool is not one)."""
    return isinstance(runs, int) and not isinstance(runs, bool) and runs > 0


def identity(cfg: DictConfig) -> dict:
    """The part of the config that determines a study's numbers (plus the policy file digest)."""
    ident = {k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k]
             for k in IDENTITY_KEYS}
    ident["runs"] = int(cfg.mc.runs)
    # The label names a study, it changes no number: `evaluate shipped:ddpg` (no label) and `mc -c ddpg`
    # (label ddpg) are one policy, one hash. It still leads the study id, so two labels never share a folder.
    # (Kept as None rather than dropped, so the hashes of unlabelled controllers did not change.)
    ident["controller"]["label"] = None
    path = ident["controller"].get("path")
    if ident["controller"].get("name") == "policy" and path:
        from fipwc_cli.controllers.policy import resolve_path

        # The model's content, not its path, identifies the study (shipped:NAME included).
        f = resolve_path(str(path))
        ident["controller"] = {**ident["controller"], "path": None, "sha256": sha256_file(f)}
        from fipwc_cli.controllers.zoo import stats_file

        stats = stats_file(f)
        if stats is not None:  # the frozen observation normalisation changes every action
            ident["controller"]["normalization_sha256"] = sha256_file(stats)
    if ident["controller"].get("name") == "ce_student":
        from fipwc_cli.controllers.ce_student import student_file

        # The nets' content, not their path, identifies the study (the shipped file when the path is null).
        f = student_file(ident["controller"].get("path"))
        ident["controller"] = {**ident["controller"], "path": None, "sha256": sha256_file(f)}
    if ident["controller"].get("name") in ("mpc", "mpc_hybrid"):
        # controller.jit (the MPC's functions compiled to C) changes no number, bit for bit
        # (tests/test_mpc_solvers.py): dropped, so compiled and interpreted runs are one study, and the hashes of
        # MPC studies made before the option existed did not change.
        ident["controller"].pop("jit", None)
    if ident["controller"].get("precision") == "float64":
        # The default, dropped so the hashes of studies made before the option existed did not change.
        ident["controller"].pop("precision")
    return without_presentation(ident)


def identity_hash(ident: dict) -> str:
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:HASH_LEN]


def hash_of_study(study: str) -> str:
    """The identity hash a study id ends with (``<controller>-<scenario>-<hash12>``)."""
    return study.rsplit("-", 1)[-1]


@dataclass(frozen=True)
class StudySpec:
    """One study: its id (the folder's name), label, scenario, seed, runs, folder and identity."""

    study: str
    controller: str
    scenario: str
    seed: int
    runs: int
    directory: Path
    identity: dict = field(default_factory=dict, compare=False, repr=False)  # computed once per study
