"""DEC Lab: modular DEC (disturbance estimation and compensation) posture control.

Sign convention (used everywhere in this package)
-------------------------------------------------
The model lives in the sagittal plane: x points forward (anterior), z points up,
and every angle is a rotation about the same medio-lateral axis +y. An angle is
positive when the upper end of the segment moves forward (forward lean); for the
support surface, positive is toes down. A joint angle is the upper link's angle
in space minus the lower link's angle in space (paper, eq. 4). Torques are
positive when they rotate the upper link forward. All quantities are SI (m, kg,
s, N, N m) and radians; degrees appear only at the edges (presets, UI) and are
converted in :mod:`declab.units`.
"""

from declab.version import __version__

__all__ = ["__version__"]
