"""Work a study does once, and rules written once: the identity is computed once per study, the controller
built once per ``fipwc mc`` process, a preset's name is presentation only for both identities (mc's and
tune's), one pointer-file writer, one ``runs`` rule."""

from __future__ import annotations

import pytest

from fipwc_cli import montecarlo
from fipwc_cli.controllers import registry
from fipwc_cli.results import store
from fipwc_cli.results.identity import identity_hash, valid_runs, without_presentation
from fipwc_cli.validate import compose

FAST = ["sim.duration=0.2", "mc.progress=false", "mc.bootstrap=10"]


def cfg_for(tmp_path, *extra):
    return compose([f"mc.studies_dir={tmp_path / 'studies'}", "mc.runs=6", "mc.chunk_size=3", *FAST, *extra])


def _count(monkeypatch, module, name: str) -> dict:
    calls = {"n": 0}
    real = getattr(module, name)

    def counted(*a, **kw):
        calls["n"] += 1
        return real(*a, **kw)

    monkeypatch.setattr(module, name, counted)
    return calls


def test_the_identity_is_computed_once_per_study(tmp_path, monkeypatch):
    """Before: spec_from_cfg and the locked run each called identity() (a policy's model file hashed twice)."""
    calls = _count(monkeypatch, montecarlo, "identity")
    d = montecarlo.run_study(cfg_for(tmp_path))
    assert calls["n"] == 1 and (d / store.RESULTS).is_file()
    spec = montecarlo.spec_from_cfg(cfg_for(tmp_path, "mc.resume=true"))
    calls["n"] = 0
    assert montecarlo.run_study(cfg_for(tmp_path, "mc.resume=true"), spec=spec) == d  # a caller's spec is used
    assert calls["n"] == 0


def test_fipwc_mc_builds_its_controller_once(in_process, monkeypatch):
    """Before: `commands.mc.check` built the controller and the run built it again (for MPC: two CasADi builds
    and trial solves). The check's build is now the run's; a second run in the process builds its own."""
    calls = _count(monkeypatch, registry, "build")
    args = ("mc", "--runs", "4", "--controller", "pd", "--out", "res", "--no-progress", "sim.duration=0.2")
    code, _, err = in_process(*args)
    assert code == 0, err
    assert calls["n"] == 1
    code, _, err = in_process(*args, "--rerun")
    assert code == 0, err
    assert calls["n"] == 2 and not montecarlo._PREPARED  # taken by the run: never reused by a later one


def test_a_prepared_controller_is_only_taken_by_the_same_config(tmp_path, monkeypatch):
    montecarlo.prepare(cfg_for(tmp_path))
    from fipwc_cli import study_chunks

    calls = _count(monkeypatch, study_chunks, "controller_from_cfg")
    montecarlo.run_study(cfg_for(tmp_path, "sim.F_max=10"))
    assert calls["n"] == 1 and montecarlo._PREPARED  # another config: built anew, the prepared one kept
    montecarlo.run_study(cfg_for(tmp_path))
    assert calls["n"] == 1 and not montecarlo._PREPARED


def test_a_renamed_disturbance_preset_is_the_same_study_for_mc_and_tune():
    """A preset's name changes no number: mc dropped it from its identity, tune's identity did not (a renamed
    copy of a preset refused an Optuna study as 'tuned with a different disturbance')."""
    from fipwc_cli.tune.optuna_study import identity as tune_identity

    a, b = compose(["+tune=pd"]), compose(["+tune=pd", "disturbance.name=renamed", "uncertainty.name=mine"])
    assert identity_hash(montecarlo.identity(a)) == identity_hash(montecarlo.identity(b))
    assert tune_identity(a, []) == tune_identity(b, [])
    assert "name" not in tune_identity(a, [])["disturbance"]
    c = compose(["+tune=pd", "disturbance=no_zdot"])
    assert identity_hash(montecarlo.identity(a)) != identity_hash(montecarlo.identity(c))
    assert tune_identity(a, []) != tune_identity(c, [])


def test_a_tune_study_recorded_with_the_preset_name_is_continued(tmp_path):
    import optuna

    from fipwc_cli.errors import ConfigError
    from fipwc_cli.tune.optuna_study import identity as tune_identity
    from fipwc_cli.tune.optuna_study import load_or_create

    cfg = compose(["+tune=pd"])
    storage = optuna.storages.InMemoryStorage()
    old = tune_identity(cfg, [])
    old["disturbance"] = {**old["disturbance"], "name": "paper"}  # what a study made before recorded
    optuna.create_study(storage=storage, study_name=str(cfg.tune.name),
                        direction="maximize").set_user_attr("identity", old)
    assert load_or_create(cfg, storage, []).user_attrs["identity"] == old
    with pytest.raises(ConfigError, match="was tuned with a different disturbance"):
        load_or_create(compose(["+tune=pd", "disturbance=no_zdot"]), storage, [])


def test_without_presentation_keeps_its_argument():
    ident = {"disturbance": {"name": "paper", "sigma": 1}, "uncertainty": {"name": "u"}, "runs": 3}
    assert without_presentation(ident) == {"disturbance": {"sigma": 1}, "uncertainty": {}, "runs": 3}
    assert ident["disturbance"]["name"] == "paper"


def test_one_runs_rule(tmp_path):
    from fipwc_cli.config import check_mc
    from fipwc_cli.errors import ConfigError

    assert [valid_runs(v) for v in (1, 10, 0, -1, True, 2.0, "3", None)] == [True, True] + [False] * 6
    with pytest.raises(ConfigError, match="runs must be a positive integer, got 0"):
        check_mc(cfg_for(tmp_path, "mc.runs=0"))
    d = tmp_path / "s"
    d.mkdir()
    store.write_json(d / store.IDENTITY, {"runs": True})
    with pytest.raises(store.StudyError, match=r"has no valid 'runs' \(got True\)"):
        store.planned_runs(d)


def test_the_pointer_file_is_one_absolute_line(tmp_path, monkeypatch):
    from fipwc_cli.results.atomic import write_pointer
    from fipwc_cli.results.catalog import studies_in

    monkeypatch.chdir(tmp_path)
    d = montecarlo.run_study(cfg_for(tmp_path))
    write_pointer(tmp_path / "job" / "study_dir.txt", d.relative_to(tmp_path))
    assert (tmp_path / "job" / "study_dir.txt").read_text() == f"{d.resolve()}\n"
    assert studies_in(tmp_path / "job") == {d.name: d.resolve()}
