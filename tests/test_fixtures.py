"""The test session's own fixtures: the sample-data folder of ``conftest.py``."""

from __future__ import annotations

import glob
import os
import subprocess
import sys
import tempfile

from conftest import DATA, ROOT


def test_a_process_the_tests_start_reuses_the_sessions_sample_folder():
    """A process that imports the tests' conftest (a multiprocessing child importing a test
    module) takes the session's folder from CARDIOMESH_TEST_DATA_DIR: it made an empty
    ``cardiomesh-test-data-*`` folder of its own before, which nothing removed (107 of them
    were found in the temporary directory)."""
    assert os.environ["CARDIOMESH_TEST_DATA_DIR"] == str(DATA) and DATA.is_dir()
    pattern = os.path.join(tempfile.gettempdir(), "cardiomesh-test-data-*")
    before = set(glob.glob(pattern))
    r = subprocess.run([sys.executable, "-c", "import conftest; print(conftest.DATA, conftest._OWN_DATA)"],
                       capture_output=True, text=True, cwd=ROOT / "tests")
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(DATA), "False"]
    assert set(glob.glob(pattern)) == before
    # without the variable (a session of its own) it makes and owns one
    env = {k: v for k, v in os.environ.items() if k != "CARDIOMESH_TEST_DATA_DIR"}
    r = subprocess.run([sys.executable, "-c", "import conftest, shutil; print(conftest.DATA, conftest._OWN_DATA); "
                        "shutil.rmtree(conftest.DATA)"], capture_output=True, text=True, cwd=ROOT / "tests", env=env)
    assert r.returncode == 0, r.stderr
    made, own = r.stdout.split()
    assert made != str(DATA) and own == "True"
    assert set(glob.glob(pattern)) == before
