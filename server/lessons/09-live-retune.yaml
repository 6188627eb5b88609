id: live-retune
title: "Retuning a live run without a bump"
teaches: >-
  A running controller can be retuned between two samples without a jump of its own, because its states carry
  over in physical units; here the observer gets an extra state while the load swings.
preset: demo
overrides:
  lanes.mfc: null
  lanes.pd: null
controls:
  - lanes.adrc.n_ext
  - lanes.adrc.omega
solution:
  lanes.adrc.n_ext: 2
solution_at: 8
steps:
  - text: >-
      The demo with ADRC alone: a 3 Nm load step at t = 4 s, and from t = 10 s the load also swings by 1.5 Nm at
      3 rad/s. Press Start and let it run.
    chart: error
  - text: >-
      While it runs, before the swinging starts at t = 10 s, raise ESO extra states to 2. The change is marked on
      the charts at the simulated time it took effect; watch the error there: no jump.
    chart: error
    equation: "(21): the ESO of order 2 + n_ext, every pole at -omega"
  - text: >-
      After t = 10 s the 4-state observer follows the swinging load, which the 3-state one lags. The goal is
      checked from t = 8 s to the end, across your change.
    chart: disturbance
goal:
  t0: 8
  t1: 16
  conditions:
    - adrc.max_e < 0.0001
    - adrc.sat_frac == 0
hints:
  - The swinging load is a sine; the 3-state observer models the disturbance as constant.
  - ESO extra states = 2, set while the run goes (or before it starts).
closing: >-
  pm1r applies a change at the next sample and carries the controller's states over in physical units: the
  observer keeps the estimates both orders share (y, y' and D) and starts D' at zero, a new beta_hat re-expresses
  the disturbance estimate for the new gain, a new window reuses the stored history. So a retune makes no bump
  of its own, and the run up to the change is bit for bit the run without it: the error across your change
  stays below 0.1 mrad. On a testbed the same rule, carry the states over, is what makes gain scheduling and live
  tuning safe.
