"""
Make ``import can_<name>`` give the package can_<name>/can_<name> in every package's tests.

With ``--import-mode=importlib`` (pytest.ini) pytest names can_sim/test/test_task.py
``can_sim.test.test_task`` and, to import it, creates a parent module ``can_sim`` from the
folder can_sim/ (a namespace package without the code) unless ``can_sim`` is imported already.
This file is loaded before any package's tests: it imports the real packages first.
"""

import importlib
import os
import sys

ROOT = os.path.dirname(os.path.abspath(__file__))
PACKAGES = ('can_ros', 'can_sim', 'can_bag', 'can_policy', 'can_bringup')

for _name in PACKAGES:
    _package_root = os.path.join(ROOT, _name)
    if _package_root not in sys.path:
        sys.path.insert(0, _package_root)
    importlib.import_module(_name)
