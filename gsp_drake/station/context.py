"""The station's Context: a new one for a run (its random generator seeded, the plant's mass
mismatch and the drives' plant part set), and the mass mismatch set in one."""

from pydrake.common import RandomGenerator
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Context, Diagram

from gsp_drake.checks import check_number
from gsp_drake.model.plant import GspPlant
from gsp_drake.station.builder import Station
from gsp_drake.station.config import MAX_MASS_SCALE, StationConfig


def station_context(diagram: Diagram, station: Station, config: StationConfig, *,
                    random_seed: int) -> Context:
    """A new Context of ``diagram`` (which holds ``station``) for a run of ``config``: its
    random generator seeded by ``random_seed`` (the scenario's), the mass mismatch and the
    drive's plant part set (an electric drive's reflected inertia and viscous friction; an
    ideal drive's: the plant's own values)."""
    context = diagram.CreateDefaultContext()
    diagram.SetRandomContext(context, RandomGenerator(random_seed))
    set_mass_scale(station.gsp, context, config.uncertainty.mass_scale)
    station.drive.apply(station.gsp, station.gsp.plant.GetMyMutableContextFromRoot(context))
    return context


def set_mass_scale(gsp: GspPlant, root_context: Context, scale: float) -> None:
    """``ClosedLoop.set_mass_scale`` for the plant ``gsp`` in ``root_context`` (ValueError
    for a scale outside the scenario file's range, (0, ``MAX_MASS_SCALE``])."""
    try:
        check_number("scale", scale, low=0.0, high=MAX_MASS_SCALE, low_open=True)
    except ValueError as error:
        raise ValueError(f"ClosedLoop.set_mass_scale: {error}") from None
    plant_context = gsp.plant.GetMyMutableContextFromRoot(root_context)
    for body in [gsp.platform, *gsp.lower, *gsp.upper]:
        M = body.default_spatial_inertia()
        body.SetSpatialInertiaInBodyFrame(plant_context, SpatialInertia(
            _scaled(body.default_mass(), scale), M.get_com(), M.get_unit_inertia()))


def _scaled(mass: float, scale: float) -> float:
    """``mass`` x ``scale`` as ``GspGeometry.with_mass_scale`` computes it (bit for bit)."""
    return float(scale) * mass
