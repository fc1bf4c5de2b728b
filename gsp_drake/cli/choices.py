"""The names ``--help`` lists (controllers, scenarios), read without importing the modules
that define them: those load Drake, and ``--help`` must not (tests/test_cli_speed.py checks
these lists against the registry and the scenarios module)."""

import importlib.metadata
import importlib.util
from pathlib import Path

# gsp_drake.control.registry.CONTROLLERS' names, in its order (the paper's five, then two).
SHIPPED_CONTROLLERS = ("pd", "adaptive_pid", "linear_smc", "finite_time_smc",
                       "finite_time_smc_sat", "super_twisting", "adaptive_smc")
ENTRY_POINT_GROUP = "gsp_drake.controllers"  # gsp_drake.control.registry.ENTRY_POINT_GROUP


def controller_names() -> list[str]:
    """The shipped controllers, then the installed entry points' names (sorted); nothing is
    imported, so a broken plugin is refused when it is used, not in ``--help``."""
    installed = {point.name for point in importlib.metadata.entry_points(
        group=ENTRY_POINT_GROUP)}
    return [*SHIPPED_CONTROLLERS, *sorted(installed - set(SHIPPED_CONTROLLERS))]


def controller_choices() -> str:
    """``pd | adaptive_pid | ...`` for a ``--controller`` help."""
    return " | ".join(controller_names())


def scenario_names() -> list[str]:
    """The shipped scenarios' names (``gsp_drake.simulation.scenarios.scenario_names``), from
    the package's folder found without running ``gsp_drake.simulation``."""
    spec = importlib.util.find_spec("gsp_drake.simulation")
    folders = spec.submodule_search_locations if spec is not None else None
    if not folders:
        return []
    return sorted(p.stem for folder in folders for p in (Path(folder) / "scenarios").glob(
        "*.yaml"))


def scenario_choices() -> str:
    """``complex_trajectory | ... | a scenario YAML file`` for a ``--scenario`` help."""
    return f"{' | '.join(scenario_names())} | a scenario YAML file"
