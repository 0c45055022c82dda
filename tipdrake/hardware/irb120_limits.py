"""IRB120 joint position and speed limits (shared/reference/irb120.md), in rad and rad/s.

The EGM side clamps every outgoing joint target to these, and the emulator's joint model
obeys the speed limits, so neither can ask the arm for something its controller would reject.
"""

from __future__ import annotations

import numpy as np

NUM_JOINTS = 6

JOINT_LOWER_RAD = np.array([-2.87979, -1.91986, -1.91986, -2.79253, -2.094395, -6.98132])
JOINT_UPPER_RAD = np.array([2.87979, 1.91986, 1.22173, 2.79253, 2.094395, 6.98132])
JOINT_MAX_SPEED_RAD_S = np.array([4.36332, 4.36332, 4.36332, 5.58505, 5.58505, 7.33038])
