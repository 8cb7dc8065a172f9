# The step test of the 000 paper (Sarajchi & Sirlantzis 2023), Section 6 and Figure 13:
# "The reference value changes every three seconds, with each gait cycle being
# completed within six seconds", shown "for two gait cycles" (12 s; Figure 16 calls
# 6-9 s the stance and 9-12 s the swing half of the second cycle), from rest at q = 0,
# tracked by Eq. 23 with Kp = diag(80, 80, 50), Kd = diag(12, 12, 2) (Figure 12).
#
# The paper prints the reference only as the curves of Figure 13A-C; the text gives
# no numbers. The targets below are those of docs/PAPERS.md's numerical check
# ((20, -40, 10) deg for 3 s, then (-10, -5, -5) deg for 3 s), which reproduces the
# reported behaviour (error about 1e-6 rad 3 s after each step with Appendix B's G);
# they are not read off the figure. Signs: docs/CONVENTIONS.md (knee flexion negative).
# Schema: README.md beside this file.
type: step
name: paper_step
description: >-
  000 paper Figure 13: two 6 s cycles of two 3 s steps from q = 0
  (targets as in docs/PAPERS.md; the paper prints no values).
repeat: 2
start_from_current: false     # blend to initial_deg first, then step from there
initial_deg: {hip: 0.0, knee: 0.0, ankle: 0.0}
settle_s: 1.0                 # rest at q = 0 before the first step
segments:
  - {duration_s: 3.0, hip_deg: 20.0, knee_deg: -40.0, ankle_deg: 10.0}
  - {duration_s: 3.0, hip_deg: -10.0, knee_deg: -5.0, ankle_deg: -5.0}
