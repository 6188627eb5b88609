id: mfc-noise
title: "Measurement noise: differences against the algebraic estimator"
teaches: >-
  MFC needs the second derivative of the measurement, and backward differences turn even a little sensor noise
  into volts; a sliding least-squares (algebraic) estimator over a window of samples does not.
preset: demo
overrides:
  duration: 8
  lanes.adrc: null
  lanes.pd: null
  measurement.noise_std: 0.00002
  lanes.mfc.derivative: difference
  lanes.mfc.window: 10
controls:
  - lanes.mfc.derivative
  - lanes.mfc.window
steps:
  - text: >-
      The sensor has 20 µrad of noise, and MFC takes y'' by backward differences, as the paper does. Press Start.
    chart: voltage
  - text: >-
      A second difference divides by T_s²: white noise of 20 µrad becomes sqrt(6) x 2e-5 / 1e-6, about 50
      rad/s² of noise in F, about 200 V through 1/alpha_hat.
    chart: disturbance
    equation: "(24): F(n) = y''(n) - alpha_hat u(n-1)"
  - text: >-
      Switch the y'' estimator to the algebraic fit and choose its window: longer windows filter more noise but
      lag behind the disturbance.
    chart: error
goal:
  conditions:
    - mfc.iae < 0.08
    - mfc.status == completed
hints:
  - The algebraic estimator with a window of 10 samples is still too noisy here.
  - A window of 20 to 40 samples meets the goal.
solution:
  lanes.mfc.derivative: algebraic
  lanes.mfc.window: 20
closing: >-
  Model-free control rests on a good y'': the paper's Simulink model gets it without noise, a real encoder does
  not. Fliess and Join's algebraic estimators are least-squares fits over a window: their noise gain falls
  roughly as window^-2.5 while their lag grows with the window, so there is a best window for each noise level.
  ADRC's observer filters the same noise by its bandwidth instead (the lesson on omega).
