"""The cueing feature's names, light to import (``gsp-drake cue --help`` lists them without
loading numpy or Drake): the shipped manoeuvres and the cue run's default controller."""

# The vehicle motions shipped in gsp_drake/cueing/manoeuvres/ (``motion_csv.load_manoeuvre``).
MANOEUVRES = ("braking_stop", "double_lane_change", "sustained_turn", "takeoff_roll",
              "bumpy_road")
DEFAULT_CONTROLLER = "finite_time_smc"  # the paper's proposed one (Sec. 3.2)
