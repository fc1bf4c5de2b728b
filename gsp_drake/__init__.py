"""gsp-drake: a Gough-Stewart platform in Drake, with SVR-initialised forward kinematics and
finite-time sliding-mode control (after Jing & Yu, Electronics 2025, 14, 2872).

Layers, each importing only from those before it (``tests/test_layers.py``): the bottom
helpers -> ``geometry`` -> ``kinematics`` -> ``model`` -> ``control`` -> ``station`` |
``stack`` -> ``simulation`` -> ``metrics`` -> ``hardware`` -> ``calibration`` -> ``cueing``
-> ``sweeps`` -> ``scoring`` -> ``paper`` -> ``cli``.

The names below are imported when first used (PEP 562), so that ``import gsp_drake`` (and
``gsp-drake --help``) does not load Drake; ``from gsp_drake import LegController`` works as
before. ``__version__`` is the installed package's (``pyproject.toml``, the one place it is
written).
"""

from typing import TYPE_CHECKING

from gsp_drake.lazy import lazy_exports
from gsp_drake.resources import package_version

if TYPE_CHECKING:  # the type checker sees the names; at run time __getattr__ imports them
    from gsp_drake.control.base import LegController as LegController
    from gsp_drake.control.registry import register_controller as register_controller
    from gsp_drake.geometry import GspGeometry as GspGeometry
    from gsp_drake.kinematics.forward import ForwardKinematics as ForwardKinematics
    from gsp_drake.kinematics.poses import inverse_kinematics as inverse_kinematics
    from gsp_drake.model.plant import add_gsp as add_gsp
    from gsp_drake.simulation.closed_loop import build_closed_loop as build_closed_loop
    from gsp_drake.simulation.closed_loop import simulate as simulate
    from gsp_drake.simulation.scenarios import load_scenario as load_scenario

# Each public name and the module that defines it.
_EXPORTS = {
    "LegController": "gsp_drake.control.base",
    "register_controller": "gsp_drake.control.registry",
    "GspGeometry": "gsp_drake.geometry",
    "ForwardKinematics": "gsp_drake.kinematics.forward",
    "inverse_kinematics": "gsp_drake.kinematics.poses",
    "add_gsp": "gsp_drake.model.plant",
    "build_closed_loop": "gsp_drake.simulation.closed_loop",
    "simulate": "gsp_drake.simulation.closed_loop",
    "load_scenario": "gsp_drake.simulation.scenarios",
}
__all__ = sorted(_EXPORTS)

__version__ = package_version()


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
