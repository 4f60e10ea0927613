"""
The Fast DDS profile the CAN stack's processes run with (``fastdds_control.xml`` beside this file).

:func:`use_control_profile` points ``FASTRTPS_DEFAULT_PROFILES_FILE`` at it before a process's
first participant exists (``init_ros``, ``composed``), so that a reliable sample lost on its
way is repaired within 50 ms instead of Fast DDS's default heartbeat period of 3 s (the XML
says why and what was measured). Left alone: a process whose ``RMW_IMPLEMENTATION`` is not
Fast DDS, and one where the user set a profiles file of their own.
"""

import os
from typing import MutableMapping, Optional

CONTROL_PROFILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'fastdds_control.xml')
"""Path of the profile (installed with the package)."""

PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
"""The variables Fast DDS reads a default profiles file from (2.x reads the first)."""


def use_control_profile(environ: Optional[MutableMapping[str, str]] = None) -> Optional[str]:
    """
    Point Fast DDS at the control profile unless the user chose otherwise; return the path set.

    Returns None when nothing was set: another RMW, a profiles file of the user's own, or the
    file missing from the install (then the middleware's defaults apply, as without it).
    Child processes inherit the setting.
    """
    env = os.environ if environ is None else environ
    if not env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp').startswith('rmw_fastrtps'):
        return None
    if any(env.get(name) for name in PROFILE_VARIABLES):
        return None
    if not os.path.isfile(CONTROL_PROFILE):
        return None
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = CONTROL_PROFILE
    return CONTROL_PROFILE
