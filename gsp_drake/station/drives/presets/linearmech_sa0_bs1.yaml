# An electric leg drive preset: a small ball-screw servo cylinder that fits Table 1 (platform
# 1.5 kg; leg forces of tens of N, ~150-200 N under the Case 3 step).
#
# Cylinder: Linearmech SA 0 PD servoactuator (ISO 15552 profile 45 mm, rod 20 mm) with ball
# screw BS1, 12 x 5 mm, driven in line (ratio RV 1:1) by the brushless servomotor BM 45 L-30.
# Its datasheet gives the screw, the efficiency and the motor's peak and stall torque, and its
# peak load checks them: 1.05 N m x 2π x 0.82 / 0.005 m = 1082 N against the 1080 N it states
# (`checks` below; tests/test_drives.py recomputes it). It leaves out the motor's torque
# constant and rotor inertia (a separate motor catalogue), the friction and the current loop:
# those are typical values from the cited sources, each marked `typical: true`, with how the
# number was taken. Every number is SI; `unit` says which.
name: linearmech_sa0_bs1
description: >-
  Linearmech SA 0 PD servoactuator, ball screw BS1 12 x 5 mm, servomotor BM 45 L-30 in line
  (RV 1:1): peak load 1080 N, continuous load at zero speed 360 N, 250 mm/s.
sources:
  datasheet:
    title: "Linearmech, 5 SA PD Series Servoactuators, 5.1 Technical Data (SA 0 PD, BS1)"
    url: "https://pdfslide.net/documents/5-sa-pd-series-servoactuators-36-linearmech-servoactuators-1-ball-screws-with.html"
  beckhoff_am3000:
    title: >-
      Beckhoff, Documentation Synchronous Servomotor AM3000 and AM3500, version 1.4
      (2011-06-20), table "Documented motors": AM3012-wC00, standstill torque 0.31 N m,
      standstill current 1.51 A, rotor moment of inertia 0.031 kg cm² (without brake)
    url: "https://scribd.com/document/731950481/AM3000-Am3500-BA-en"
  pittman_14201:
    title: >-
      Ametek Pittman 14201S003 motor data sheet: friction torque 8.5e-3 N m, viscous damping
      1.1e-5 N m s
    url: "https://cdn.shopify.com/s/files/1/0568/0716/2056/files/Ametek_Pittman_14201S003.pdf"
  ti_spraco3:
    title: >-
      Texas Instruments, application report SPRACO3 (2019): the default current-loop
      bandwidth is 1/18 of the sampling frequency
    url: "https://www.ti.com/document-viewer/ja-jp/lit/html/SPRACO3/observation-id-7ad3135c-8406-4a37-d141-6188ab66d63e"
parameters:
  screw_lead:
    value: 0.005
    unit: m/rev
    source: datasheet
    note: "ball screw BS1, diameter x lead 12 x 5 mm; ratio RV 1:1, 5 mm per motor revolution"
  efficiency:
    value: 0.82
    unit: "1"
    source: datasheet
    note: "total actuator efficiency, SA 0 PD BS1"
  torque_constant:
    value: 0.2053
    unit: N m/A
    source: beckhoff_am3000
    typical: true
    note: >-
      not in the datasheet: standstill torque / standstill current of the AM3012, the motor
      of that table nearest in torque to the BM 45 L-30 (stall torque 0.35 N m, datasheet):
      0.31 N m / 1.51 A
  current_limit:
    value: 5.115
    unit: A
    source: datasheet
    note: >-
      the datasheet's peak torque over the torque constant: 1.05 N m / 0.2053 N m/A, so that
      the drive's peak force is the datasheet's peak load (checks.peak_force)
  rotor_inertia:
    value: 3.1e-6
    unit: kg m²
    source: beckhoff_am3000
    typical: true
    note: >-
      not in the datasheet: the AM3012's 0.031 kg cm² (same motor as the torque constant).
      The 12 mm x 0.5 m screw adds ~8e-6 kg m² (solid steel), which this preset leaves out
  viscous_friction:
    value: 17.4
    unit: N s/m
    source: pittman_14201
    typical: true
    note: >-
      not in the datasheet: a small servomotor's viscous damping, 1.1e-5 N m s per rad/s,
      at the rod: D (2π/lead)² = 17.4 N s/m
  coulomb_friction:
    value: 10.7
    unit: N
    source: pittman_14201
    typical: true
    note: >-
      not in the datasheet: a small motor's friction torque, 8.5e-3 N m, at the rod:
      T_f 2π/lead = 10.7 N (ball-nut preload and rod-seal drag, not given, would add to it)
  current_loop_bandwidth:
    value: 500.0
    unit: Hz
    source: ti_spraco3
    typical: true
    note: >-
      not in the datasheet (a property of the servo drive): sampling frequency / 18 at a
      10 kHz current sampling is 556 Hz; rounded down to 500 Hz
checks:
  peak_force:
    value: 1080.0
    unit: N
    source: datasheet
    note: "peak load F_p (intermittent): torque_constant x current_limit x 2π x efficiency / lead"
  continuous_force:
    value: 360.0
    unit: N
    source: datasheet
    note: "continuous load at zero speed F_0: stall torque 0.35 N m x 2π x 0.82 / 0.005 m"
