# Healthy periodic gait for WALK: the truncated Fourier series of
# exo_control.trajectories.WINTER_APPROX_FOURIER_DEG (approximate normative sagittal
# angles after Winter 2009 / Perry & Burnfield 2010; adult, see the module), signs of
# docs/CONVENTIONS.md. Schema: README.md beside this file.
type: gait
name: walk
description: >-
  Slow therapy walk: normative shape, 1.6 s stride (75 steps/min; typically developing
  children of 8-12 walk at about 1.0 s), full amplitude, cadence ramped in over 2 s.
cycle_s: 1.6          # stride time heel strike to heel strike, s
amplitude_scale: 1.0  # scale about the standing posture q = 0, (0, 1.2]
ramp_in_s: 2.0        # cadence ramp from zero, s
cycles: 0             # 0: walk until HOLD is requested
