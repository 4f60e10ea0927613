"""
Make ``import can_ros`` give the package can_ros/can_ros, not the folder can_ros/.

With ``--import-mode=importlib`` (pytest.ini) pytest names this file ``can_ros.test.conftest``
and, to import it, creates a parent module ``can_ros`` from the repository folder can_ros/
(a namespace package without the code). Put the real package first and drop that stand-in.
"""

import importlib
import os
import sys

_PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _PACKAGE_ROOT not in sys.path:
    sys.path.insert(0, _PACKAGE_ROOT)
_stand_in = sys.modules.get('can_ros')
if _stand_in is not None and getattr(_stand_in, '__file__', None) is None:
    del sys.modules['can_ros']
    _real = importlib.import_module('can_ros')
    for _name in ('test', 'test.conftest'):
        if f'can_ros.{_name}' in sys.modules and _name == 'test':
            _real.test = sys.modules['can_ros.test']
