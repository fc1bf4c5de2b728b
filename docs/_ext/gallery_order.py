"""The gallery's order: from a first controller to the studies (sphinx-gallery's
``within_subsection_order``, named by string in conf.py so the configuration stays
picklable)."""

from __future__ import annotations

ORDER = (
    "plot_own_controller.py",
    "plot_own_geometry.py",
    "plot_meshcat_replay.py",
    "plot_sweep_heatmap.py",
    "plot_score_controller.py",
    "plot_calibration.py",
    "plot_cueing_braking.py",
)


class ExampleOrder:
    """Sort key of sphinx-gallery: the examples in ``ORDER``, any other after them by name.

    Args:
        src_dir: the gallery's source folder (sphinx-gallery passes it).
    """

    def __init__(self, src_dir: str) -> None:
        self.src_dir = src_dir

    def __call__(self, filename: str) -> tuple[int, str]:
        """The key of one example file.

        Args:
            filename: the example's file name.

        Returns:
            (its place in ``ORDER``, or after them all; its name).
        """
        place = ORDER.index(filename) if filename in ORDER else len(ORDER)
        return place, filename

    def __repr__(self) -> str:
        return f"<{type(self).__name__}>"
