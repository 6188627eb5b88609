id: wrong-beta
title: "A wrong b_hat: ADRC's one model parameter"
teaches: >-
  ADRC needs one number about the plant, its input gain beta_hat, and works badly when it is far off: the
  observer then blames the controller's own voltage on the disturbance.
preset: demo
overrides:
  duration: 8
  lanes.mfc: null
  lanes.pd: null
  lanes.adrc.beta_hat: 1.0
controls:
  - lanes.adrc.beta_hat
steps:
  - text: >-
      This ADRC uses the paper's beta_hat = 1, the motor's gain. The controlled output here is the link, whose
      gain is eta k_i/(J R) = 0.062 rad/(s² V). Press Start and look at the error after the load step at t = 4 s.
    chart: error
    equation: "(5): q'' = D + beta u"
  - text: >-
      The control law divides by beta_hat: with 16 times the true gain it asks for 1/16 of the voltage it needs,
      and the observer has to make up the rest as 'disturbance'.
    chart: disturbance
    equation: "(9): u = (q_ref'' + k_p e + k_d e' - x3) / beta_hat"
  - text: Set beta_hat closer to the link's true gain and run again.
goal:
  conditions:
    - adrc.iae < 0.003
    - adrc.sat_frac == 0
hints:
  - The true gain is in the first step.
  - beta_hat = 0.062 rad/(s² V).
solution:
  lanes.adrc.beta_hat: 0.062
closing: >-
  ADRC lumps everything it does not know into the total disturbance D, but the one thing it must know is how
  strongly the voltage acts: beta_hat. Too large, and the loop is sluggish and leans on the observer; too small
  (try 0.01), and the loop is over-excited and the voltage rattles. This goal holds for beta_hat within about a
  third of the true gain; MFC's alpha_hat plays the same part, with a twist (the lesson on alpha_hat).
