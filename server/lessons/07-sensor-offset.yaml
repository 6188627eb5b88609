id: sensor-offset
title: "C2's sensor offset: what the controller sees and where the link is"
teaches: >-
  A disturbance added to the measurement cannot be rejected, because the controller cannot tell it from motion;
  the same disturbance acting on the load is rejected.
preset: C2-motor
overrides:
  duration: 5
controls:
  - disturbance.where
steps:
  - text: >-
      The paper's C2 adds a constant 10 to the measured output. Press Start and compare y, what the controllers
      see, with q, where the motor really is.
    chart: output
  - text: >-
      Both controllers drive y onto the reference: after the first second their IAE (on y) grows slowly, while
      IAE true (on q) grows by about 10 rad s every second, since q sits 10 rad away.
    chart: metrics
    equation: "(5): q'' = D + beta u, with y = q + d measured"
  - text: >-
      Move the same disturbance to where a real one acts, the load torque (Disturbance shape, enters at), and
      run again.
goal:
  conditions:
    - adrc.iae_true < 0.5
    - mfc.iae_true < 0.5
hints:
  - '"enters at": the load torque.'
solution:
  disturbance.where: load
closing: >-
  Disturbance rejection acts on what the loop is told: an offset on the sensor is, for the controller,
  indistinguishable from the link being elsewhere, so ADRC and MFC both faithfully steer the wrong angle (the
  paper's C2 is, in this sense, a test of tracking a shifted measurement). A load torque of 10 Nm, in contrast,
  enters the dynamics, appears in the lumped disturbance that the ESO and the F estimate chase, and is
  cancelled. pm1r's iae_true and the d_true signal exist to make this difference visible.
