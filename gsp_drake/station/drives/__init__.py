"""The legs' drives: their configuration (one dataclass per kind) and the electric model
(motor, ball screw, current loop) with its shipped presets (``presets/``)."""
