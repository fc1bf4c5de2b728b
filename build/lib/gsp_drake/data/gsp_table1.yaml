# The Gough-Stewart platform of Jing & Yu (Electronics 2025, 14, 2872), Table 1.
# This file is the single source of truth for the default geometry: GspGeometry.default()
# reads it, and models/gough_stewart.sdf is generated from it (gsp-drake generate-model).
#
# Frames: B is the base frame (welded to the world, W = B), P the moving platform's frame.
# base_points are p_BoAi_B (universal-joint centres), platform_points are p_PoBi_P
# (ball-joint centres), metres.
base_points:
  - [0.7818, 0.6235, 0.0]
  - [-0.7818, 0.6235, 0.0]
  - [-0.9309, 0.3654, 0.0]
  - [-0.1490, -0.9888, 0.0]
  - [0.1490, -0.9888, 0.0]
  - [0.9309, 0.3654, 0.0]
platform_points:
  - [0.0868, 0.4924, 0.0]
  - [-0.0868, 0.4924, 0.0]
  - [-0.4698, -0.1710, 0.0]
  - [-0.3830, -0.3214, 0.0]
  - [0.3830, -0.3214, 0.0]
  - [0.4698, -0.1710, 0.0]
# Not given by the paper (our choice): platform origin p_BoPo_B at home, level orientation.
home_position: [0.0, 0.0, 1.0]
# Table 1: platform mass (kg) and rotational inertia about its centre of mass, I_Pcm_P (kg m^2).
platform_mass: 1.5
platform_inertia: [0.08, 0.08, 0.08]
# Table 1: each leg has a lower section (on the universal joint) and an upper section (on the
# ball joint), 0.1 kg each, centre of mass 0.5 m from the section's outer joint, inertia
# diag(0.00625, 0.00625, 0) about the centre of mass in the leg frame (z along the leg).
leg_section_mass: 0.1
leg_section_com_offset: 0.5
leg_section_inertia: [0.00625, 0.00625, 0.0]
# Our choices: the length of each section (visual only; the leg length r_i is the distance
# from the universal-joint centre to the ball centre, the prismatic coordinate itself),
# the stroke (prismatic position limits, m) and the actuator effort limit (N). The effort
# limit is far above every controller's demand in the paper's cases (< 200 N), so the
# plant's clamp never acts in the study; it is there to catch a runaway controller.
leg_section_length: 1.0
stroke_limits: [1.0, 1.5]
max_leg_force: 2000.0
