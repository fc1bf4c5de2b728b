"""The station's Context: a new one for a run (its random generator seeded, the plant's mass
mismatch and the drives' plant part set), and the mass mismatch set in one."""

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Context, Diagram

from gsp_drake.model.plant import GspPlant
from gsp_drake.station.builder import Station
from gsp_drake.station.config import MAX_MASS_SCALE, StationConfig
from gsp_drake.station.drives.electric import apply_drive_parameters


def station_context(diagram: Diagram, station: Station, config: StationConfig, *,
                    random_seed: int) -> Context:
    """A new Context of ``diagram`` (which holds ``station``) for a run of ``config``: its
    random generator seeded by ``random_seed`` (the scenario's), the mass mismatch and the
    drives' reflected inertia and viscous friction set."""
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(random_seed))
    set_mass_scale(station.gsp, context, config.uncertainty.mass_scale)
    if station.drives is not None:  # reflected inertia and viscous friction
        apply_drive_parameters(station.gsp, station.gsp.plant.GetMyMutableContextFromRoot(
            context), station.drives.params)
    return context


def set_mass_scale(gsp: GspPlant, root_context: Context, scale: float):
    """``ClosedLoop.set_mass_scale`` for the plant ``gsp`` in ``root_context``."""
    def bad(why):
        shown = scale.item() if isinstance(scale, np.generic) else scale
        raise ValueError(f"ClosedLoop.set_mass_scale: scale = {shown!r}: {why}")

    if isinstance(scale, bool) or not isinstance(
            scale, (int, float, np.integer, np.floating)) or not np.isfinite(scale):
        bad("must be a finite number")
    if not 0 < scale <= MAX_MASS_SCALE:
        bad(f"must be in (0, {MAX_MASS_SCALE:g}]")
    plant_context = gsp.plant.GetMyMutableContextFromRoot(root_context)
    for body in [gsp.platform, *gsp.lower, *gsp.upper]:
        M = body.default_spatial_inertia()
        body.SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia(
            _scaled(body.default_mass(), scale), M.get_com(), M.get_unit_inertia()))


def _scaled(mass, scale):
    """``mass`` x ``scale`` as ``GspGeometry.with_mass_scale`` computes it (bit for bit)."""
    return float(scale) * mass
