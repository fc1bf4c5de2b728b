"""The paper's study: Cases 1-3 and their metrics, tables and figures, the FK study (Case 4),
the design figures, and ``reproduce`` (all of them into one folder)."""
