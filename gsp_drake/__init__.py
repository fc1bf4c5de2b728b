"""gsp-drake: a Gough-Stewart platform in Drake, with SVR-initialised forward kinematics and
finite-time sliding-mode control (after Jing & Yu, Electronics 2025, 14, 2872)."""

from gsp_drake.geometry import GspGeometry

__all__ = ["GspGeometry"]
__version__ = "0.1.0"
