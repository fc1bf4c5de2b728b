"""Controllers that command what a platform must not do, for the station's safety envelope
(``tests.rogue_controllers:Class`` on the command line)."""

import numpy as np

from gsp_drake.control.base import LegController


class Runaway(LegController):
    """PD for 50 ms, then every leg pushed out at the effort limit (2000 N)."""

    uses_model = False

    def forces(self, context, e1, e2):
        if context.get_time() < 0.05 - 1e-9:
            return -500.0 * e1 - 10.0 * e2
        return np.full(6, 2000.0)
