"""
Make ``import can_bringup`` give the package can_bringup/can_bringup, not the folder can_bringup/.

With ``--import-mode=importlib`` (pytest.ini) pytest names this file ``can_bringup.test.conftest``
and, to import it, creates a parent module ``can_bringup`` from the repository folder can_bringup/
(a namespace package without the code). Put the real package first and drop that stand-in.
"""

import importlib
import os
import sys

_PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _PACKAGE_ROOT not in sys.path:
    sys.path.insert(0, _PACKAGE_ROOT)
_stand_in = sys.modules.get('can_bringup')
if _stand_in is not None and getattr(_stand_in, '__file__', None) is None:
    del sys.modules['can_bringup']
    _real = importlib.import_module('can_bringup')
    for _name in ('test', 'test.conftest'):
        if f'can_bringup.{_name}' in sys.modules and _name == 'test':
            _real.test = sys.modules['can_bringup.test']
