"""What a user who installs the wheel gets: configs inside the package, the CLI working from any folder, and
``gymnasium.make("fipwc/FIPWC-v0")`` in a fresh interpreter with no prior import (``_fipwc_gymnasium.py``)."""

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

from tests.conftest import REPO

ENV = {k: v for k, v in os.environ.items() if k not in ("FIPWC_CONF_DIR", "PYTHONPATH")}

# A fresh interpreter makes the env by its plain id and steps it; fipwc_cli is imported by make, not before.
MAKE_BY_PLAIN_ID = """
import sys
import gymnasium
assert "fipwc_cli" not in sys.modules, sorted(m for m in sys.modules if m.startswith("fipwc"))
spec = gymnasium.spec("fipwc/FIPWC-v0")
env = gymnasium.make("fipwc/FIPWC-v0")
obs, _ = env.reset(seed=0)
obs, reward, term, trunc, _ = env.step(env.action_space.sample())
import fipwc_cli
assert gymnasium.registry["fipwc/FIPWC-v0"] is spec  # fipwc_cli found it registered: no second registration
print(obs.shape, bool(reward < 0), term, trunc, sys.modules["fipwc_cli"].__file__)
"""
# `python -c` in that venv: the .pth file ran (its hook module is loaded) and imported neither Gymnasium nor fipwc.
AT_START = ("import sys; print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('gymnasium', 'fipwc_cli', '_fipwc_gymnasium', 'numpy', 'pandas')))")


def _venv(tmp_path: Path, name: str) -> tuple[Path, str]:
    """A fresh venv whose dependencies come from this environment's site-packages through a .pth (its own .pth
    files, among them the editable install of this checkout, are not processed there)."""
    venv = tmp_path / name
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    with open(os.path.join(site, "deps.pth"), "w") as f:
        f.write(sysconfig.get_paths()["purelib"] + "\n")
    return py, site


def _python(py: Path, code: str, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(py), "-c", code], cwd=cwd, capture_output=True, text=True, env=ENV, timeout=timeout)


def test_installed_wheel_runs_from_an_unrelated_folder(tmp_path):
    whl_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(REPO),
                    "-w", str(whl_dir)], check=True, capture_output=True, timeout=300)
    (whl,) = list(whl_dir.glob("fipwc-*.whl"))
    names = zipfile.ZipFile(whl).namelist()
    assert "fipwc_cli/conf/config.yaml" in names and "fipwc_cli/conf/controller/pd.yaml" in names
    assert "fipwc_cli/policies/ddpg/model.zip" in names and "fipwc_cli/policies/ce_student/student.npz" in names
    assert {"fipwc-gymnasium.pth", "_fipwc_gymnasium.py"} <= set(names)  # at the top of site-packages
    py, site = _venv(tmp_path, "venv")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(whl)],
                   check=True, capture_output=True, timeout=300)
    work = tmp_path / "elsewhere"
    work.mkdir()
    fipwc = str(py.parent / "fipwc")
    r = subprocess.run([fipwc, "--version"], cwd=work, capture_output=True, text=True, env=ENV, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "fipwc 0.1.0", r.stderr
    where = _python(py, "import fipwc_cli.paths as p; print(p.conf_dir())", work).stdout.strip()
    assert where.startswith(site), where  # the packaged configs, not this checkout's
    # the installed wheel computes with this checkout's code, so the two share stored studies
    from fipwc_cli.results.code_version import code_version

    got = _python(py, "from fipwc_cli.results.code_version import PACKAGE, code_version as v; print(PACKAGE, v())",
                  work).stdout.split()
    assert got[0].startswith(site) and got[1] == code_version(), got
    r = subprocess.run([fipwc, "mc", "--runs", "20", "--controller", "pd", "--no-progress", "sim.duration=0.5"],
                       cwd=work, capture_output=True, text=True, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr
    assert len(list((work / "outputs" / "studies").glob("pd-paper-*/results.parquet"))) == 1
    r = subprocess.run([fipwc, "mc", "--runs", "2", "--controller", "ce_student", "--no-progress", "sim.duration=0.2"],
                       cwd=work, capture_output=True, text=True, env=ENV, timeout=300)  # its nets are package data
    assert r.returncode == 0, r.stderr
    assert len(list((work / "outputs" / "studies").glob("ce_student-paper-*/results.parquet"))) == 1

    r = _python(py, AT_START, work)
    assert (r.returncode, r.stdout.strip(), r.stderr) == (0, "['_fipwc_gymnasium']", "")
    r = _python(py, MAKE_BY_PLAIN_ID, work, timeout=300)
    assert r.returncode == 0, r.stderr
    shape, negative, term, trunc, where = r.stdout.split()
    assert (shape, negative, term, trunc) == ("(6,)", "True", "False", "False") and where.startswith(site), r.stdout

    # Half-uninstalled (files deleted by hand, the .pth left): no registration, then no error at all.
    pkg = Path(site, "fipwc_cli")
    pkg.rename(pkg.with_name("fipwc_cli.removed"))
    r = _python(py, "import gymnasium; print('fipwc/FIPWC-v0' in gymnasium.registry)", work, timeout=120)
    assert (r.returncode, r.stdout.strip(), r.stderr) == (0, "False", ""), r.stderr
    for stale in [Path(site, "_fipwc_gymnasium.py"), *Path(site, "__pycache__").glob("_fipwc_gymnasium.*")]:
        stale.unlink()
    r = _python(py, "import gymnasium; print('fipwc/FIPWC-v0' in gymnasium.registry)", work, timeout=120)
    assert (r.returncode, r.stdout.strip(), r.stderr) == (0, "False", ""), r.stderr


def test_editable_install_registers_the_plain_env_id_too(tmp_path):
    """``pip install -e .``: the .pth file comes with setuptools' editable wheel (setup.py), and its hook module is
    this checkout's. Only the registration is checked here; making the env is the same code as the wheel's."""
    py, site = _venv(tmp_path, "venv")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                    "--no-build-isolation", "-e", str(REPO)], check=True, capture_output=True, timeout=300)
    assert Path(site, "fipwc-gymnasium.pth").is_file()
    work = tmp_path / "elsewhere"
    work.mkdir()
    r = _python(py, AT_START, work)
    assert (r.returncode, r.stdout.strip(), r.stderr) == (0, "['_fipwc_gymnasium']", "")
    code = ("import sys, gymnasium; s = gymnasium.spec('fipwc/FIPWC-v0'); assert 'fipwc_cli' not in sys.modules; "
            "print(s.entry_point, sys.modules['_fipwc_gymnasium'].__file__)")
    r = _python(py, code, work, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["fipwc_cli.env:FIPWCEnv", str(REPO / "_fipwc_gymnasium.py")]
