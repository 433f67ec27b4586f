"""The sandbox worker loads as the Sandbox starts it: ``python -I``, the standard library and numpy.

Neither ``reference_gen/__init__`` (which imports MuJoCo through the executor) nor the
``reference_gen.sandbox`` package may run in the worker: its modules are loaded by file path.
"""

from __future__ import annotations

import json
import subprocess
import sys

from reference_gen.sandbox import transport

# Load the worker module the way ``python -I worker.py`` does (every top-level statement, not
# main()), import numpy as main() does, and list the modules that appeared.
_PROBE = """
import json, runpy, sys
before = set(sys.modules)
runpy.run_path(sys.argv[1], run_name="_sandbox_worker_under_test")
import numpy
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def test_worker_imports_only_the_standard_library_and_numpy():
    out = subprocess.run(
        [sys.executable, "-I", "-c", _PROBE, str(transport._WORKER_PATH)],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    loaded = json.loads(out.stdout)
    tops = {name.split(".")[0] for name in loaded}
    assert "mujoco" not in tops
    assert not {t for t in tops if t in ("reference_gen", "mimic_envs", "mimic_cli")}
    foreign = {
        t
        for t in tops
        if t not in sys.stdlib_module_names and t != "numpy" and not t.startswith("_mimic_sandbox")
    }
    assert not foreign, f"the worker imported {sorted(foreign)}"
    assert any(t.startswith("_mimic_sandbox") for t in tops), "its sibling modules load by path"
