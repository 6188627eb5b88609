id: eso-bandwidth
title: "ESO bandwidth: tracking the disturbance against the noise"
teaches: >-
  The observer bandwidth omega trades how fast ADRC follows the disturbance against how much sensor noise it
  lets into the voltage.
preset: demo
overrides:
  duration: 8
  lanes.mfc: null
  lanes.pd: null
  measurement.noise_std: 0.0001
  lanes.adrc.omega: 400
controls:
  - lanes.adrc.omega
steps:
  - text: >-
      The sensor now has 0.1 mrad of noise. Press Start: with omega = 400 rad/s the observer follows the noise
      too, and the voltage swings between its limits.
    chart: voltage
    equation: "(23): L = [3 omega, 3 omega², omega³]"
  - text: >-
      The observer's gains grow as powers of omega (l3 = omega³ for the disturbance estimate x3): the faster the
      observer, the more of the sensor's noise reaches d_hat, and through it the voltage. Watch d_hat against
      the true disturbance.
    chart: disturbance
  - text: >-
      The Analysis panel draws the same trade-off for the linearised loop: the noise-to-u magnitude rises with
      omega at high frequencies, while the disturbance-to-error curve drops. Move omega and watch both.
    chart: analysis
  - text: >-
      Lower omega until the voltage is calm (its total variation tv_u is under 2500 V) while the error after the
      load step stays small (IAE under 1.5 mrad s). Too low, and the observer is too slow for the load.
    chart: metrics
goal:
  conditions:
    - adrc.iae < 0.0015
    - adrc.tv_u < 2500
hints:
  - Halve omega a few times and watch tv_u and IAE move in opposite directions.
  - Between 30 and 50 rad/s both hold.
solution:
  lanes.adrc.omega: 40
closing: >-
  An extended state observer is a filter: its bandwidth is the one knob that sets how fast the disturbance
  estimate follows the truth and how much measurement noise reaches the voltage. The paper's omega = 300 rad/s
  suits a noise-free simulation; a real encoder wants it as low as the disturbance allows. Place the observer a
  few times faster than the disturbance and the loop, and no faster.
