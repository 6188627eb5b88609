id: euler-limit
title: "The forward-Euler ESO and its stability limit"
teaches: >-
  A textbook forward-Euler observer goes unstable in the loop well before its own limit omega T_s < 2, and an
  exact (zero-order-hold) discretisation of the same observer does not.
preset: C1-motor
overrides:
  duration: 3
  lanes.mfc: null
  lanes.adrc.omega: 1500
controls:
  - lanes.adrc.omega
  - lanes.adrc.discretization
steps:
  - text: >-
      The motor reading of C1, with a fast observer: omega = 1500 rad/s at T_s = 1 ms, discretised with forward
      Euler as the paper's Simulink model would be. Press Start and watch the voltage.
    chart: voltage
  - text: >-
      Euler's observer alone has its error poles at z = 1 - omega T_s: stable while omega T_s < 2 (the server
      refuses omega >= 2000 rad/s here). In the loop, with the voltage fed back, the margin is gone sooner.
    equation: "(8), discretised: x(n+1) = x(n) + T_s (A x(n) + B u(n) + L (y(n) - x1(n)))"
  - text: >-
      Make the loop calm again: either a lower omega, or the exact discretisation (ESO discretisation: exact
      (ZOH)) at the same omega.
    chart: output
goal:
  conditions:
    - adrc.status == completed
    - adrc.sat_frac == 0
    - adrc.iae < 0.25
hints:
  - The ZOH observer puts its poles at z = exp(-omega T_s), inside the unit circle for any omega.
  - Set the ESO discretisation to exact (ZOH).
solution:
  lanes.adrc.discretization: zoh
closing: >-
  A discrete-time observer is its own system: forward Euler of eq. (8) is stable only for omega T_s < 2, and in
  the closed loop (the observer's estimate drives u, which drives the observer) the loop breaks down already
  between 1000 and 1500 rad/s at 1 ms. The exact zero-order-hold observer has the same continuous-time design
  and stays stable at any bandwidth; pm1r's presets other than the paper's use it.
