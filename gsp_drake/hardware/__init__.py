"""Sim-to-real over LCM: the station alone (``gsp-drake hardware-sim``, what a platform's
driver is), the controller stack alone (``gsp-drake control``), and both in one process over
``memq://`` (``gsp-drake simulate --over-lcm``). The messages are ``gsp_drake.lcmtypes``."""
