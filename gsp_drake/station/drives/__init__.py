"""The legs' drives: the ``drives:`` section and the registry of kinds (``config``), one
dataclass per kind with its own methods (``ideal.IdealDrive``, ``electric.ElectricDrive``),
what they share (``base``), and the electric model (motor, ball screw, current loop) with its
numbers and shipped presets (``parameters``, ``presets/``)."""
