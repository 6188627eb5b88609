id: pd-integral
title: "The PD baseline: what an integral does, and what it cannot"
teaches: >-
  Without a disturbance estimate a PD loop sags under a load until k_p e balances it, and an integral gain
  removes that offset only as fast as it builds up; ADRC and MFC remove it as fast as they estimate it.
preset: demo
overrides:
  duration: 10
  lanes.adrc: null
  lanes.mfc: null
controls:
  - lanes.pd.ki
steps:
  - text: >-
      The PD baseline on the demo: the same feed-forward and PD law as ADRC and MFC, no estimate of the
      disturbance. Press Start and watch the error after the 3 Nm load step at t = 4 s.
    chart: error
    equation: "(19): u* = k_p e + k_d e'"
  - text: >-
      The error settles where k_p e balances the load's acceleration: a constant offset. Add an integral gain
      k_i and run again; the goal is checked from t = 6 s to 10 s.
    chart: output
goal:
  t0: 6
  t1: 10
  conditions:
    - pd.iae < 0.004
    - pd.max_e < 0.002
hints:
  - k_i of a few is too slow for this window.
  - k_i = 20 1/s³.
solution:
  lanes.pd.ki: 20
closing: >-
  An integral removes a constant offset, but only as fast as the integral builds up, and a faster one (larger
  k_i) costs damping. ADRC and MFC remove the load at the speed of their estimate, and also follow a load that
  varies, which an integral cannot. That is the case the paper makes for disturbance rejection; compare the
  demo's three lanes.
