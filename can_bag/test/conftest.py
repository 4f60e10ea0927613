"""
Make ``import can_bag`` give the package can_bag/can_bag, not the folder can_bag/.

With ``--import-mode=importlib`` (pytest.ini) pytest names this file ``can_bag.test.conftest``
and, to import it, creates a parent module ``can_bag`` from the repository folder can_bag/
(a namespace package without the code). Put the real package first and drop that stand-in.
"""

import importlib
import os
import sys

_PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _PACKAGE_ROOT not in sys.path:
    sys.path.insert(0, _PACKAGE_ROOT)
_stand_in = sys.modules.get('can_bag')
if _stand_in is not None and getattr(_stand_in, '__file__', None) is None:
    del sys.modules['can_bag']
    _real = importlib.import_module('can_bag')
    for _name in ('test', 'test.conftest'):
        if f'can_bag.{_name}' in sys.modules and _name == 'test':
            _real.test = sys.modules['can_bag.test']
