id: mfc-alpha
title: "MFC's alpha_hat: why the true gain is not the best"
teaches: >-
  MFC re-estimates F from the last sample's voltage, and that loop converges only when alpha_hat is
  comfortably above the plant's true gain.
preset: demo
overrides:
  duration: 8
  lanes.adrc: null
  lanes.pd: null
  lanes.mfc.alpha_hat: 0.062
controls:
  - lanes.mfc.alpha_hat
steps:
  - text: >-
      This MFC uses alpha_hat = 0.062 rad/(s² V), exactly the link's true gain. Press Start and watch the
      voltage.
    chart: voltage
  - text: >-
      F is estimated from the measured acceleration and the voltage of the last sample. With an ideal y''
      alpha_hat = alpha would cancel F within one sample, with no margin; but y'' comes late, from a window of past
      samples, and the late corrections overshoot and build up until the voltage saturates.
    chart: disturbance
    equation: "(24): F(n) = y''(n) - alpha_hat u(n-1)"
  - text: Raise alpha_hat until the voltage is calm (tv_u below 100 V) and the error tiny.
    chart: metrics
    equation: "(17): u = (q_ref'' + k_p e + k_d e' - F) / alpha_hat"
goal:
  conditions:
    - mfc.tv_u < 100
    - mfc.iae < 0.001
hints:
  - The preset's own value is 4 times the true gain.
  - alpha_hat = 0.25 rad/(s² V).
solution:
  lanes.mfc.alpha_hat: 0.25
closing: >-
  In MFC alpha_hat is less an estimate to get right than a gain of the F loop. With an ideal y'' the voltage
  obeys u(n) = (1 - alpha/alpha_hat) u(n-1) + ...: alpha_hat = alpha cancels at once, below alpha/2 the loop
  diverges. The derivative estimator's lag (here an algebraic window of 10 samples) eats that margin, so
  alpha_hat at the true gain oscillates; a few times the true gain damps it, and much larger only slows F down
  (try 2). The paper's alpha_hat = 1 is 16 times the link's gain: safely damped, and slow.
