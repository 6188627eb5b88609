id: sine-extra-states
title: "C3's sine disturbance and the observer's extra states"
teaches: >-
  A 3-state ESO models the disturbance as constant and lags a fast sine; an extra state for its derivative
  lets ADRC follow it, as the paper suggests.
preset: C3-motor
overrides:
  duration: 5
controls:
  - lanes.adrc.n_ext
steps:
  - text: >-
      C3 adds 0.05 sin(12 t) to the sensor. Press Start: MFC, which re-estimates F at every sample, tracks
      better than ADRC (the paper's finding).
    chart: error
  - text: >-
      The ESO's last state obeys x3' = L3 (y - x1): a model of a constant disturbance. A sine at 12 rad/s
      is fast for it.
    chart: disturbance
    equation: "(7): the 3-state ESO takes the disturbance's derivative as 0; (22): (s + omega)^3"
  - text: >-
      The Analysis panel shows why, in the frequency domain: the marker at 12 rad/s reads how much of the
      sensor's sine each controller leaves in the error. Compare ADRC's share with MFC's there.
    chart: analysis
  - text: >-
      Add observer states (ESO extra states): 2 estimates D and D', 3 also D''. Watch ADRC's share at the
      12 rad/s marker fall as you do, then make ADRC's IAE lower than MFC's.
    chart: metrics
goal:
  conditions:
    - adrc.iae < mfc.iae
hints:
  - One more state is enough.
  - ESO extra states = 2.
solution:
  lanes.adrc.n_ext: 2
closing: >-
  The ESO estimates what its model says the disturbance can do: with n_ext = 1 it is a constant between
  corrections, with 2 a ramp, with 3 a parabola. A sine is better followed by a ramp than by a constant, and
  ADRC then beats MFC on C3. Each state adds a power of omega to the gains and one more pole to place (at this
  omega the 5-state observer is no better than the 4-state one): the disturbance's model is a design choice,
  as the paper's conclusion says.
