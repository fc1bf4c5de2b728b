"""Controllers by reference: the shipped ones by name, controllers registered from Python
(``register_controller``), controllers installed packages declare in the entry-point group
``gsp_drake.controllers``, and any ``package.module:Class`` (a ``LegController`` subclass
importable from the user's environment). The CLI, the sweeps, the study and the tests resolve
every controller here.

A class's parameters type (a ``ControllerParameters`` dataclass, whose numeric fields become
Context parameters) is read from the class attribute ``parameters_type``, else from the
annotation or the default of its ``__init__``'s ``parameters`` argument; a class without one
is built with no arguments and has no Context parameters. Its label and colour are the class
attributes ``label`` and ``color`` if it has them, else its name and the next colour of a
cycle. Every refusal is a one-line ``ValueError`` naming the reference.
"""

import dataclasses
import importlib
import importlib.metadata
import inspect
import re
import types
import typing
from pathlib import Path

import numpy as np

from gsp_drake.control.adaptive_pid import AdaptivePidController, AdaptivePidParameters
from gsp_drake.control.adaptive_smc import AdaptiveSmcController, AdaptiveSmcParameters
from gsp_drake.control.base import ControllerParameters, LegController
from gsp_drake.control.finite_time_smc import FiniteTimeSmcController, FiniteTimeSmcParameters
from gsp_drake.control.linear_smc import LinearSmcController, LinearSmcParameters
from gsp_drake.control.pd import PdController, PdParameters
from gsp_drake.control.super_twisting import SuperTwistingController, SuperTwistingParameters
from gsp_drake.errors import described, one_line, shorten

ENTRY_POINT_GROUP = "gsp_drake.controllers"
NAME_PATTERN = re.compile(r"[a-z][a-z0-9_]*")  # snake_case: never mistaken for module:Class
_REFERENCE = re.compile(r"([A-Za-z_][\w.]*):([A-Za-z_][\w.]*)")
# Colours of the controllers that do not choose one (the shipped ones use the other tab10s).
COLOR_CYCLE = ("tab:olive", "tab:cyan", "tab:gray", "navy", "gold", "teal", "crimson",
               "black", "lime", "sienna")


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """One controller: ``build(parameters)`` (or ``build()`` without a ``parameters_type``)
    makes it; ``defaults`` are settings this entry fixes on top of the dataclass defaults.

    Attributes:
        name: the reference it is resolved by.
        label: its name in the paper's tables and the plots' legends.
        color: the matplotlib colour of its curves.
        parameters_type: its ``ControllerParameters`` dataclass (None: no parameters).
        build: the ``LegController`` subclass.
        defaults: settings over the dataclass defaults (e.g. ``switching: saturation``).
    """

    name: str  # the reference it is resolved by
    label: str  # as in the paper's tables and the plots' legends
    color: str  # matplotlib colour of its curves
    parameters_type: type[ControllerParameters] | None
    build: type[LegController]
    defaults: dict[str, typing.Any] = dataclasses.field(default_factory=dict)

    def parameter_names(self) -> list[str]:
        """Every field of the parameters dataclass.

        Returns:
            The field names ([] without a parameters dataclass).
        """
        if self.parameters_type is None:
            return []
        return [f.name for f in dataclasses.fields(self.parameters_type)]

    def parameter_types(self) -> dict[str, typing.Any]:
        """The type hint of each field of the parameters dataclass.

        Returns:
            Field name -> type hint ({} without a parameters dataclass).
        """
        if self.parameters_type is None:
            return {}
        hints = typing.get_type_hints(self.parameters_type)
        return {name: hints[name] for name in self.parameter_names()}

    def default_parameters(self) -> ControllerParameters | None:
        """The parameters this entry builds its controller with when given none.

        Returns:
            The dataclass with this entry's ``defaults`` (None without a parameters type).
        """
        return None if self.parameters_type is None else self.parameters_type(**self.defaults)

    def parameters(self, **values: typing.Any) -> ControllerParameters | None:
        """The parameters dataclass with ``values`` over the defaults, validated.

        The controller is not built (a LeafSystem costs memory that Drake keeps).

        Args:
            **values: parameter name -> value.

        Returns:
            The validated dataclass (None for a controller without parameters).

        Raises:
            ValueError: naming the controller and the parameter.
        """
        if self.parameters_type is None:
            if values:
                raise ValueError(
                    f"controller {self.name!r} has no parameter {sorted(values)[0]!r}: its "
                    f"class declares no parameters type (set the class attribute "
                    f"parameters_type, or annotate __init__'s parameters argument)")
            return None
        known = self.parameter_names()
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"controller {self.name!r} has no parameter {unknown[0]!r}: its "
                             f"parameters are {known}")
        given = {**self.defaults, **values}
        missing = [f.name for f in dataclasses.fields(self.parameters_type)
                   if f.name not in given and f.default is dataclasses.MISSING
                   and f.default_factory is dataclasses.MISSING]
        if missing:
            raise ValueError(f"controller {self.name!r} needs the parameter {missing[0]!r} "
                             "(it has no default)")
        try:
            parameters = self.parameters_type(**given)
        except TypeError as error:
            raise ValueError(f"controller {self.name!r}: {one_line(error)}") from None
        for field in self.parameters_type.numeric_fields():
            value = getattr(parameters, field.name)
            try:
                numbers = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                numbers = None
            per_leg = field.metadata.get("per_leg")
            if numbers is None or numbers.ndim > (1 if per_leg else 0) or \
                    isinstance(value, (str, bytes)):
                raise ValueError(f"controller {self.name!r}: {field.name} must be a number"
                                 f"{' or six' if per_leg else ''}, got "
                                 f"{shorten(repr(value))}")
        try:
            parameters.validate()
            parameters.to_vector()  # what the Context will hold: six per-leg values, numbers
        except (TypeError, ValueError) as error:
            raise ValueError(f"controller {self.name!r}: {one_line(error)}") from None
        return parameters

    def make(self, **parameters: typing.Any) -> LegController:
        """A new controller.

        Args:
            **parameters: values over the defaults.

        Returns:
            The controller (a new LeafSystem).

        Raises:
            ValueError: an unknown or invalid parameter, or the class's ``__init__`` raised
                ("controller NAME failed to build: TypeName: message").
        """
        values = self.parameters(**parameters)
        try:
            controller = self.build() if values is None else self.build(values)
        except Exception as error:  # the class's own __init__: one line naming it
            raise ValueError(f"controller {self.name!r} failed to build: "
                             f"{described(error)}") from error
        controller.registry_name = self.name  # its failures name it as the user did
        return controller

    @property
    def uses_model(self) -> bool:
        """Whether the controller needs the FK estimator and the leg-space model."""
        return self.build.uses_model


CONTROLLERS = {entry.name: entry for entry in (
    ControllerEntry("pd", "PD", "tab:blue", PdParameters, PdController),
    ControllerEntry("adaptive_pid", "APID", "tab:green", AdaptivePidParameters,
                    AdaptivePidController),
    ControllerEntry("linear_smc", "LSM", "tab:red", LinearSmcParameters, LinearSmcController),
    ControllerEntry("finite_time_smc", "Prop SM", "tab:purple", FiniteTimeSmcParameters,
                    FiniteTimeSmcController),
    ControllerEntry("finite_time_smc_sat", "PropSat", "tab:orange", FiniteTimeSmcParameters,
                    FiniteTimeSmcController, {"switching": "saturation"}),
    # Beyond the paper: second-order sliding modes on the same model.
    ControllerEntry("super_twisting", "STA", "tab:brown", SuperTwistingParameters,
                    SuperTwistingController),
    ControllerEntry("adaptive_smc", "ASTA", "tab:pink", AdaptiveSmcParameters,
                    AdaptiveSmcController),
)}
"""The shipped controllers by name (the paper's five, then two beyond the paper)."""

_registered: dict[str, ControllerEntry] = {}  # register_controller's, in order
_entry_points: dict[str, importlib.metadata.EntryPoint] | None = None  # read once, lazily
_resolved: dict[str, ControllerEntry] = {}  # entry points and module:Class, by reference
_colors_used = 0


def _next_color() -> str:
    global _colors_used
    color = COLOR_CYCLE[_colors_used % len(COLOR_CYCLE)]
    _colors_used += 1
    return color


def _check_name(name: object, what: str) -> None:
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise ValueError(f"{what} {name!r} is not a controller name: use lower-case letters, "
                         "digits and underscores, starting with a letter")


def _describe(point: importlib.metadata.EntryPoint) -> str:
    dist = getattr(point, "dist", None)
    where = f" of {dist.name} {dist.version}" if dist is not None else ""
    return f"entry point {point.name} = {point.value!r}{where}"


def _load_entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    """Name -> EntryPoint of the group, read once; a name given twice, a shipped or registered
    name, or a name that is not snake_case is refused (nothing is imported here)."""
    global _entry_points
    if _entry_points is not None:
        return _entry_points
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        _check_name(point.name, f"{_describe(point)}:")
        if point.name in CONTROLLERS or point.name in _registered:
            raise ValueError(f"two controllers named {point.name!r}: the "
                             f"{'shipped' if point.name in CONTROLLERS else 'registered'} "
                             f"one and {_describe(point)}")
        other = found.get(point.name)
        if other is not None and other.value != point.value:
            raise ValueError(f"two controllers named {point.name!r}: {_describe(other)} and "
                             f"{_describe(point)}")
        found.setdefault(point.name, point)  # one distribution seen twice on sys.path: once
    _entry_points = dict(sorted(found.items()))
    return _entry_points


def clear_controller_cache() -> None:
    """Forgets the resolved references and the entry points read.

    For a plugin installed in a running process; registered names stay, imported modules are
    not reloaded.
    """
    global _entry_points
    _entry_points = None
    _resolved.clear()


def _parameters_annotation(cls: type[LegController], parameter: inspect.Parameter
                           ) -> type[ControllerParameters] | None:
    """The ControllerParameters dataclass ``parameter``'s annotation names, or None."""
    try:
        annotation = typing.get_type_hints(cls.__init__).get("parameters", parameter.annotation)
    except Exception:  # an unresolvable forward reference: take the raw annotation
        annotation = parameter.annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        options = typing.get_args(annotation)
    else:
        options = (annotation,)
    found = [a for a in options if isinstance(a, type) and issubclass(a, ControllerParameters)
             and dataclasses.is_dataclass(a)]
    return found[0] if len(found) == 1 else None


def _parameters_of(ref: str, cls: type[LegController]
                   ) -> tuple[type[ControllerParameters] | None, dict[str, typing.Any]]:
    """(parameters type or None, defaults) of a controller class."""
    declared = getattr(cls, "parameters_type", None)
    defaults: dict[str, typing.Any] = {}
    constructor = next(k for k in cls.__mro__ if "__init__" in vars(k))
    shipped = [e for e in CONTROLLERS.values() if e.build is constructor and not e.defaults]
    if declared is None and shipped:  # a shipped class, or a subclass keeping its __init__
        declared = shipped[0].parameters_type
    try:
        signature = inspect.signature(cls)
    except (TypeError, ValueError):
        signature = None
    if declared is None and signature is not None and "parameters" in signature.parameters:
        parameter = signature.parameters["parameters"]
        declared = _parameters_annotation(cls, parameter)
        default = parameter.default
        if isinstance(default, ControllerParameters) and dataclasses.is_dataclass(default):
            if declared is None or isinstance(default, declared):
                declared = type(default)
                defaults = {f.name: getattr(default, f.name)
                            for f in dataclasses.fields(default)}
    if declared is not None and not (isinstance(declared, type) and
                                     issubclass(declared, ControllerParameters) and
                                     dataclasses.is_dataclass(declared)):
        raise ValueError(f"controller {ref!r}: parameters_type must be a ControllerParameters "
                         f"dataclass, got {declared!r}")
    if signature is not None:
        try:
            signature.bind(*(() if declared is None else (None,)))
        except TypeError as error:
            call = "with no arguments" if declared is None else "with its parameters alone"
            raise ValueError(f"controller {ref!r}: {cls.__name__} cannot be built {call} "
                             f"({one_line(error)})") from None
    return declared, defaults


def _entry_of_class(ref: str, cls: typing.Any, *, label: str | None = None,
                    color: str | None = None) -> ControllerEntry:
    if not (isinstance(cls, type) and issubclass(cls, LegController)):
        raise ValueError(f"controller {ref!r}: {cls!r} is not a LegController subclass")
    if cls.forces is LegController.forces:
        raise ValueError(f"controller {ref!r}: {cls.__name__} does not implement "
                         "forces(context, e1, e2)")
    parameters_type, defaults = _parameters_of(ref, cls)
    label = label if label is not None else getattr(cls, "label", None) or cls.__name__
    if not isinstance(label, str) or not label.strip():
        raise ValueError(f"controller {ref!r}: label must be a non-empty string, got {label!r}")
    color = color if color is not None else getattr(cls, "color", None)
    if color is None:
        color = _next_color()
    else:
        _check_color(ref, color)
    return ControllerEntry(ref, label, color, parameters_type, cls, defaults)


def _check_color(ref: str, color: object) -> None:
    from matplotlib.colors import is_color_like  # only for a controller that names a colour

    if not is_color_like(color):
        raise ValueError(f"controller {ref!r}: color {color!r} is not a matplotlib colour")


def _import_reference(ref: str, module_name: str, attribute: str) -> object:
    try:
        target = importlib.import_module(module_name)
    except Exception as error:  # ImportError, or any error the module raises while importing
        raise ValueError(f"controller {ref!r}: module {module_name!r} does not import: "
                         f"{type(error).__name__}: {one_line(error)}") from None
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ValueError(f"controller {ref!r}: module {module_name!r} has no "
                             f"{attribute!r}")
        target = getattr(target, part)
    return target


def _from_entry_point(point: importlib.metadata.EntryPoint) -> ControllerEntry:
    try:
        cls = point.load()
    except Exception as error:
        raise ValueError(f"controller {point.name!r} ({_describe(point)}) does not load: "
                         f"{type(error).__name__}: {one_line(error)}") from None
    return _entry_of_class(point.name, cls)


def resolve_controller(ref: str) -> ControllerEntry:
    """The registry entry of a controller reference.

    Args:
        ref: a shipped or registered name, an entry point's name, or
            ``package.module:Class``.

    Returns:
        Its entry (resolved once, then cached).

    Raises:
        ValueError: one line naming ``ref`` if it does not resolve.
    """
    if not isinstance(ref, str):
        raise ValueError(f"controller must be a name or 'package.module:Class', got {ref!r}")
    if ref in _resolved:
        return _resolved[ref]
    if ":" in ref:
        match = _REFERENCE.fullmatch(ref.strip())
        if match is None:
            raise ValueError(f"controller {ref!r} is not a name nor 'package.module:Class'")
        entry = _entry_of_class(ref, _import_reference(ref, *match.groups()))
        _resolved[ref] = entry
        return entry
    points = _load_entry_points()  # also refuses a plugin that takes a shipped name
    if ref in CONTROLLERS:
        return CONTROLLERS[ref]
    if ref in _registered:
        return _registered[ref]
    if ref in points:
        entry = _from_entry_point(points[ref])
        _resolved[ref] = entry
        return entry
    raise ValueError(f"unknown controller {ref!r}: choose one of {controller_names()} or give "
                     "'package.module:Class'")


def register_controller(name: str, cls: type[LegController], *, label: str | None = None,
                        color: str | None = None) -> ControllerEntry:
    """Makes ``cls`` a controller named ``name`` for this process, as the shipped ones are.

    Args:
        name: snake_case, not taken by a shipped, registered or installed controller.
        cls: a ``LegController`` subclass implementing ``forces``.
        label: its name in tables and legends (default: its ``label`` attribute or class
            name).
        color: a matplotlib colour (default: its ``color`` attribute or the next of a cycle).

    Returns:
        The new registry entry.

    Raises:
        ValueError: the name is taken or bad, or ``cls`` is not a usable controller.
    """
    _check_name(name, "register_controller:")
    points = _load_entry_points()
    if name in CONTROLLERS or name in _registered or name in points:
        where = "shipped" if name in CONTROLLERS else \
            "registered" if name in _registered else _describe(points[name])
        raise ValueError(f"register_controller: two controllers named {name!r}: the name is "
                         f"taken ({where})")
    entry = _entry_of_class(name, cls, label=label, color=color)
    _registered[name] = entry
    return entry


def registered_only(ref: str) -> bool:
    """Whether ``ref`` names a controller of ``register_controller`` in this process only
    (a Dask worker, a process of its own, does not know it)."""
    return ref in _registered


def controller_names() -> list[str]:
    """Every controller by name.

    Returns:
        The shipped ones (the paper's order), the registered ones, then the installed entry
        points.
    """
    return [*CONTROLLERS, *_registered, *_load_entry_points()]


def controller_entry(name: str) -> ControllerEntry:
    """``resolve_controller`` (the older name).

    Args:
        name: a controller reference.

    Returns:
        Its registry entry.
    """
    return resolve_controller(name)


def check_controller(ref: str, parameters: dict[str, typing.Any]) -> None:
    """Checks a reference and its parameters without building a LeafSystem.

    Args:
        ref: a controller reference.
        parameters: parameter name -> value.

    Raises:
        ValueError: naming the controller and the parameter, if ``ref`` does not resolve or
            does not take ``parameters``.
    """
    resolve_controller(ref).parameters(**parameters)


def make_controller(ref: str, **parameters: typing.Any) -> LegController:
    """A new controller by reference.

    Args:
        ref: a controller reference (see ``resolve_controller``).
        **parameters: values over its defaults.

    Returns:
        The controller.

    Raises:
        ValueError: ``ref`` does not resolve, or a parameter is unknown or invalid.
    """
    return resolve_controller(ref).make(**parameters)


def read_parameters_file(path: str | Path, controller: str | None = None
                         ) -> tuple[str | None, dict[str, typing.Any]]:
    """(controller, parameters) of a parameters file, as ``gsp-drake tune`` writes it::

        controller: pd            # optional: whom the parameters are for
        parameters: {kp: 900.0, kd: 25.0}

    checked against the controller (``controller`` if the file names none); ValueError
    naming the file and what is wrong."""
    from gsp_drake import files

    data, _ = files.read_yaml(path, "parameters file")
    where = f"parameters file {path}"
    if not isinstance(data, dict) or not isinstance(data.get("parameters"), dict):
        raise ValueError(f"{where}: must be a mapping with 'parameters: {{name: value}}' "
                         "(and optionally 'controller: NAME')")
    unknown = sorted(set(data) - {"controller", "parameters"})
    if unknown:
        raise ValueError(f"{where}: unknown field {shorten(unknown[0])!r} (fields: "
                         "controller, parameters)")
    named = data.get("controller")
    if named is not None and controller is not None and named != controller:
        raise ValueError(f"{where}: is for controller {named!r}, not {controller!r}")
    target = named if named is not None else controller
    if target is None:
        raise ValueError(f"{where}: names no controller: add 'controller: NAME'")
    try:
        check_controller(target, data["parameters"])
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None
    return target, dict(data["parameters"])
