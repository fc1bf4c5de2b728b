"""A subsystem Diagram's exported ports by name: the one helper behind ``Station.port`` and
``ControllerStack.port`` (the two sides of the station's boundary)."""

from pydrake.systems.framework import Diagram, InputPort, OutputPort


def exported_port(diagram: Diagram, name: str) -> InputPort | OutputPort:
    """The input port ``name`` of ``diagram`` if it has one, else its output port ``name``
    (Drake's RuntimeError names a port it has neither of)."""
    if diagram.HasInputPort(name):
        return diagram.GetInputPort(name)
    return diagram.GetOutputPort(name)


class ExportedPorts:
    """A mixin for a handle whose ``diagram`` is a subsystem: ``port(name)``."""

    diagram: Diagram

    def port(self, name: str) -> InputPort | OutputPort:
        """An exported port of the subsystem by name.

        Args:
            name: an input or output port's name (see the class's system block).

        Returns:
            The Diagram's port.
        """
        return exported_port(self.diagram, name)
