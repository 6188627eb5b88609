id: plant-and-gear
title: "The plant and its gear: why the paper's C1 saturates"
teaches: >-
  Through the 1:21 gear the motor turns 21 times as far as the link, so following the paper's sin(t) with the
  link asks for more voltage than the 12 V supply has.
preset: C1
overrides:
  duration: 4
  lanes.mfc: null
controls:
  - reference.amplitude
steps:
  - text: >-
      Press Start and watch the voltage: it sits at ±12 V most of the time, and the metrics table says how
      much of the run was saturated.
    chart: voltage
  - text: >-
      The link angle q is eta qm with eta = 1/21, so the motor must accelerate 21 times as hard as the link.
      At the motor the inertia J = 0.083 kg m² needs about 1.7 Nm to swing the link through sin(t), roughly 16 V
      across R = 2.23 Ohm with k_i = 0.241 Nm/A.
    equation: "(1), (3), (4): J qm'' = tau_m - ..., tau_m = k_i u / R + ..., q = eta qm"
  - text: >-
      Lower the reference amplitude (Reference, amplitude) until the voltage never reaches its limit and the
      link follows closely, then start again.
    chart: output
goal:
  conditions:
    - adrc.sat_frac == 0
    - adrc.max_e < 0.05
hints:
  - The voltage the link needs grows with the amplitude of its acceleration, which is the amplitude of sin(t).
  - "16 V for an amplitude of 1 rad: 12 V leaves room for well under 0.75 rad once the start-up is included."
  - Try 0.25 rad.
solution:
  reference.amplitude: 0.25
closing: >-
  Read literally, case C1 is beyond the testbed: the link cannot follow sin(t) within 12 V, so the paper's
  figures of the link reading are figures of a saturated loop. Read with the motor angle as the output (the
  C1-motor preset) the same sin(t) needs about 1 V, and beta_hat = alpha_hat = 1 fit the plant's gain
  k_i/(J R) = 1.30 rad/(s² V). A controller cannot give the plant more than its supply has: no estimate of the
  disturbance helps when the voltage is saturated.
