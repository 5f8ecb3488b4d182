"""What a user who installs the wheel gets: configs inside the package, the CLI working from any folder."""

import os
import subprocess
import sys
import sysconfig
import zipfile

from tests.conftest import REPO


def test_installed_wheel_runs_from_an_unrelated_folder(tmp_path):
    whl_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", str(REPO),
                    "-w", str(whl_dir)], check=True, capture_output=True, timeout=300)
    (whl,) = list(whl_dir.glob("fipwc-*.whl"))
    names = zipfile.ZipFile(whl).namelist()
    assert "fipwc_cli/conf/config.yaml" in names and "fipwc_cli/conf/controller/pd.yaml" in names
    assert "fipwc_cli/policies/ddpg/model.zip" in names
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # The dependencies come from this environment's site-packages through a .pth (its own .pth files, among
    # them the editable install of this checkout, are not processed there), the package from the wheel.
    with open(os.path.join(site, "deps.pth"), "w") as f:
        f.write(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(whl)],
                   check=True, capture_output=True, timeout=300)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("FIPWC_CONF_DIR", "PYTHONPATH")}
    fipwc = str(venv / "bin" / "fipwc")
    r = subprocess.run([fipwc, "--version"], cwd=work, capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "fipwc 0.1.0", r.stderr
    where = subprocess.run([str(py), "-c", "import fipwc_cli.paths as p; print(p.conf_dir())"], cwd=work,
                           capture_output=True, text=True, env=env).stdout.strip()
    assert where.startswith(site), where  # the packaged configs, not this checkout's
    r = subprocess.run([fipwc, "mc", "--runs", "20", "--controller", "pd", "--no-progress", "sim.duration=0.5"],
                       cwd=work, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert len(list((work / "outputs" / "studies").glob("pd-paper-*/results.parquet"))) == 1
