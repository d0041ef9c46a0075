"""numba compiles in memory, with one warning line, when no cache directory is writable."""

import os
import shutil
import subprocess
import sys

from cdpr_drake.model.scalars import CACHE_FALLBACK_WARNING

PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _as_a_user_who_obeys_permissions():
    # Root writes into read-only folders; without these capabilities it obeys the mode bits.
    if os.geteuid() != 0:
        return []
    assert shutil.which("setpriv"), "running as root needs util-linux's setpriv for this test"
    return ["setpriv", "--bounding-set=-dac_override,-dac_read_search"]


def _read_only_copy_of_the_package(tmp_path):
    root = tmp_path / "site"
    shutil.copytree(os.path.join(PACKAGE, "cdpr_drake"), root / "cdpr_drake",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for folder, dirs, files in os.walk(root):
        for name in files:
            os.chmod(os.path.join(folder, name), 0o444)
        os.chmod(folder, 0o555)
    return root


def test_the_cli_starts_with_a_read_only_package_home_and_cache_dir(tmp_path):
    site = _read_only_copy_of_the_package(tmp_path)
    read_only = tmp_path / "read_only"
    read_only.mkdir()
    read_only.chmod(0o555)
    env = {**os.environ, "PYTHONPATH": str(site), "HOME": str(read_only),
           "NUMBA_CACHE_DIR": str(read_only / "numba"), "XDG_CACHE_HOME": str(read_only)}
    code = ("import sys, numpy as np, cdpr_drake as cd\n"
            "assert cd.__file__.startswith(sys.argv[1]), cd.__file__\n"
            "rig = cd.load_rig()\n"
            "print(cd.wire_geometry(rig, rig.home_position, np.eye(3)).lengths[0])\n"
            "from cdpr_drake.cli import main\n"
            "sys.exit(main(['scenario', '--set', 'duration=1.5']))\n")
    try:
        done = subprocess.run(_as_a_user_who_obeys_permissions()
                              + [sys.executable, "-c", code, str(site)],
                              env=env, cwd=tmp_path, capture_output=True, text=True,
                              timeout=600)
    finally:
        for folder, dirs, files in os.walk(tmp_path):
            os.chmod(folder, 0o755)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [CACHE_FALLBACK_WARNING]
    first, rest = done.stdout.split("\n", 1)
    assert abs(float(first) - 0.60683) < 1e-4  # w1's home length, docs/model.md §2
    assert "duration: 1.5" in rest
    assert not os.path.exists(read_only / "numba")
