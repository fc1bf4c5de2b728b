"""gsp-drake: a Gough-Stewart platform in Drake, with SVR-initialised forward kinematics and
finite-time sliding-mode control (after Jing & Yu, Electronics 2025, 14, 2872).

Layers, each importing only from those before it: ``resources``/``geometry`` ->
``kinematics`` -> ``model`` -> ``control`` -> ``simulation`` -> ``study`` -> ``cli``.

The names below are imported when first used (PEP 562), so that ``import gsp_drake`` (and
``gsp-drake --help``) does not load Drake; ``from gsp_drake import LegController`` works as
before. ``__version__`` is the installed package's (``pyproject.toml``, the one place it is
written).
"""

import importlib

from gsp_drake.resources import package_version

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


def __getattr__(name: str) -> object:
    """The public name ``name``, imported from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'gsp_drake' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
