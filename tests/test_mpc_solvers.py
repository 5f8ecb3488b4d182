"""The MPC's other solver set-ups (benchmarks/mpc_solvers.py measures them): ``controller.jit`` (the NLP's functions
compiled to C, cached) gives the default's results bit for bit and loads from its cache without compiling again;
``controller.solver=fatrop`` (the NLP in fatrop's stage order) solves the same problem, to the solvers' tolerance;
bad values fail in one line."""

from __future__ import annotations

import numpy as np
import pytest

from fipwc_cli.controllers import mpc_jit
from fipwc_cli.controllers.mpc import build_mpc
from fipwc_cli.errors import ControllerError
from fipwc_cli.sim.batch import rollout
from tests.test_mpc import Recorder, conf, scenario

SMALL = {"horizon": 2, "hold": 1, "replan": 1}
"""Two steps, re-planned every step: the compiled code (0.6 MB of C) compiles in seconds."""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIPWC_JIT_CACHE", str(tmp_path / "jit"))
    return tmp_path / "jit"


def _run(ctrl, sc, runs=(0, 1)):
    rec = Recorder(ctrl)
    r = rollout(rec, sc, 1000, np.array(runs))
    return r, np.array(rec.u)


@pytest.mark.parametrize("name", ["mpc", pytest.param("mpc_hybrid", marks=pytest.mark.slow)])
def test_jit_gives_the_same_bits_and_is_cached(cache, name):
    sc = scenario(0.3, "paper")
    node = conf(name, **SMALL)
    ref, u_ref = _run(build_mpc(node, sc), sc)
    ctrl = build_mpc({**node, "jit": True}, sc)
    assert ctrl.problem.compiled
    libs = sorted(cache.glob("mpc_*.so"))
    assert len(libs) == 1 and not list(cache.glob(".mpc_*"))  # no partial file left behind
    r, u = _run(ctrl, sc)
    np.testing.assert_array_equal(u, u_ref)  # every force, bit for bit
    np.testing.assert_array_equal(r.reward, ref.reward)
    again = build_mpc({**node, "jit": True}, sc)
    assert not again.problem.compiled  # loaded from the cache
    np.testing.assert_array_equal(_run(again, sc)[1], u_ref)


@pytest.mark.slow
def test_jit_of_another_problem_is_another_library(cache):
    sc = scenario(0.3, "paper")
    build_mpc(conf(**SMALL, jit=True), sc)
    assert not build_mpc(conf(**SMALL, jit=True), sc).problem.compiled
    assert build_mpc(conf(**{**SMALL, "horizon": 3}, jit=True), sc).problem.compiled
    assert build_mpc(conf(**SMALL, jit=True, angle_limit=1.0), sc).problem.compiled
    assert len(list(cache.glob("mpc_*.so"))) == 3


def test_jit_without_a_compiler_fails_in_one_line(cache, monkeypatch):
    monkeypatch.setattr(mpc_jit, "CC", "no-such-compiler-fipwc")
    with pytest.raises(ControllerError, match=r"controller.jit needs a C compiler") as e:
        build_mpc(conf(**SMALL, jit=True), scenario(0.3, "paper"))
    assert "\n" not in str(e.value)


def test_jit_is_not_part_of_the_study_identity():
    """Compiled or not, the same numbers: one study, and the hash of an MPC study from before the key existed."""
    from fipwc_cli.config import register_configs
    from fipwc_cli.results.identity import identity, identity_hash
    from fipwc_cli.validate import compose

    register_configs()
    for name in ("mpc", "mpc_hybrid", "mpc_oracle"):
        off, on = (identity(compose([f"controller={name}", f"controller.jit={v}"])) for v in ("false", "true"))
        assert "jit" not in off["controller"] and identity_hash(off) == identity_hash(on)


@pytest.mark.parametrize("bad", ["yes", 1, None])
def test_jit_must_be_a_boolean(bad):
    with pytest.raises(ControllerError, match=r"^controller.jit must be true or false, got .*; e.g. controller.jit="):
        build_mpc(conf(jit=bad), scenario(0.3, "paper"))


@pytest.mark.parametrize("name", ["mpc", "mpc_hybrid"])
def test_fatrop_in_stage_order_solves_the_same_problem(name):
    """fatrop (interior point, stage-wise Riccati) and the SQP converge to the same plan: the first solve's
    forces agree to 1e-5 N, and a few re-plans of two runs to the solvers' tolerance."""
    sc = scenario(0.3, "paper")
    sqp = build_mpc(conf(name, horizon=20, solver_options={"max_iter": 50, "tol_pr": 1e-10, "tol_du": 1e-10}), sc)
    fat = build_mpc(conf(name, horizon=20, solver="fatrop"), sc)
    assert fat.problem.staged and not sqp.problem.staged
    x = np.array([[0.01, -0.02, 0.03, 0.1, -0.02, 0.05]])
    for c in (sqp, fat):
        c.reset(1)
    np.testing.assert_allclose(fat(x), sqp(x), atol=1e-5)
    np.testing.assert_allclose(fat.plan, sqp.plan, atol=1e-5)
    r_sqp, u_sqp = _run(sqp, sc)
    r_fat, u_fat = _run(fat, sc)
    assert r_fat.solver_failures.sum() == 0
    np.testing.assert_allclose(u_fat, u_sqp, atol=1e-4)
    np.testing.assert_allclose(r_fat.reward, r_sqp.reward, rtol=1e-6)


@pytest.mark.slow
def test_two_builders_at_once_compile_one_library(cache):
    """Two builds of one problem at the same time: one compiles under the lock, the other waits and loads it."""
    from concurrent.futures import ThreadPoolExecutor

    sc = scenario(0.3, "paper")
    plain = build_mpc(conf(**SMALL), sc).problem
    with ThreadPoolExecutor(2) as ex:
        done = list(ex.map(lambda _: mpc_jit.library(plain.ca, plain.solver), range(2)))
    assert sorted(c for _, c in done) == [False, True] and done[0][0] == done[1][0]
    assert [p.name for p in cache.glob("*.so")] == [done[0][0].name]


@pytest.mark.slow
def test_jit_where_flock_is_refused_still_builds(cache, monkeypatch):
    """A file system without flock (some network ones): the atomic rename alone keeps the cache valid."""
    import fcntl

    def refuse(*a):
        raise OSError("flock not supported")

    monkeypatch.setattr(fcntl, "flock", refuse)
    sc = scenario(0.3, "paper")
    assert build_mpc(conf(**SMALL, jit=True), sc).problem.compiled
    assert not build_mpc(conf(**SMALL, jit=True), sc).problem.compiled


@pytest.mark.parametrize(("name", "ng"), [("mpc", "[6, 0, 0, 0]"), ("mpc_hybrid", "[11, 5, 5, 0]")])
def test_fatrop_detects_the_stages(capfd, name, ng):
    """structure_detection auto finds one stage per shooting interval (6 states, 1 control; x0 = p and, in the
    hybrid, the force limits of each interval's steps as its stage constraints), not one dense block."""
    build_mpc(conf(name, horizon=15, solver="fatrop", solver_options={"verbose": True}), scenario(0.3, "paper"))
    out = capfd.readouterr()
    assert f"N 3, nx [6, 6, 6, 6], nu [1, 1, 1, 0], ng {ng}" in out.out + out.err
