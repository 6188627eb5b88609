"""The linearised sampled-data loop of each lane, in the frequency domain: why one controller wins.

For a scenario and each of its lanes, the loop as the kernel runs it, linearised:

- the plant of eqs. (1)-(3) about a rest point (gravity's slope M G L eta^2 cos(eta qm_rest) / J at the chosen
  angle, viscous friction and back-EMF as damping), **without** Coulomb friction and the voltage saturation
  (both nonlinear, both left out and said so in :attr:`Analysis.neglected`), and without quantisation;
- discretised exactly: the voltage is held over each sample (zero-order hold), the input-voltage and load-torque
  disturbances are continuous sines that the plant integrates between samples;
- the controller sample by sample as the kernel runs it: ADRC corrects its ESO with y(n), computes u(n) from the
  corrected state (eqs. (9), (19)) and predicts (Euler or ZOH, any ``n_ext``); MFC's eq. (24)
  F(n) = y''(n) - alpha_hat u(n-1) and eq. (17) with y' and y'' from its estimator (backward differences, the
  algebraic FIR window, or the exact derivatives of the plant); PD/PID likewise, its integral as the kernel sums it.

A sine of frequency omega at one input and every signal of the loop is, in steady state, a sine of the same
frequency at the samples: a phasor times z^n with z = exp(j omega T_s). The loop's equations at that z are a
small linear system in the phasors of the plant state, the voltage and the controller's states; its solution for
a unit input is the frequency response. FIR estimators enter as their polynomials in z^-1 (a 1000-sample window
costs a polynomial evaluation, not a 1000-state system). The same system with the loop broken at the plant input
gives the loop gain. The poles come from python-control (imported at the first call, not with ``sim_core``):
the ZOH plant (``control.sample_system``) and the controller as a discrete state space, closed by
``control.feedback``; a test holds that loop and the equations in z equal. Above POLE_DEGREE_MAX states (a long
FIR window) the equations' determinant, a polynomial in z, gives stability by the argument principle.

Each lane also says where a run must stay for this view to describe it (:class:`LinearRange`): the voltage off
its limit, and the output near enough to the rest point that gravity's changed slope alters the plant at the
loop's crossover by at most PLANT_CHANGE_LIMIT (the server judges runs against it, ``server/services/linear_view.py``).

Inputs (unit sine of frequency omega): ``reference`` (q_ref [rad], its analytic q_ref' and q_ref'' fed forward as
the kernel does), ``output_disturbance`` (added to the measured output [rad], its derivatives given to the exact
estimator), ``input_disturbance`` (added to the voltage after the controller [V]), ``load_torque`` (tau_d of
eq. (1) [Nm]), ``noise`` (added to the measurement at the samples [rad], no derivatives). Outputs: ``y`` (the
measured output [rad]), ``e`` = q_ref - y [rad], ``u`` (the controller's voltage [V]) and ``d_hat`` (ESO x3 or MFC's
F [rad/s^2]; PD has none).

The package, one noun a module: ``types`` (what an analysis gives back), ``plant`` (the linearised plant, its rest
point and ZOH), ``loops`` (the controllers in z and the loop they close), ``margins``, ``poles``, ``linear_range``
(where the view holds) and ``frequency`` (``analyze``).
"""

from .frequency import (
    DEFAULT_POINTS,
    MAX_FREQUENCIES,
    MAX_REQUEST_FREQUENCIES,
    analyze,
    default_omega,
    preload,
)
from .linear_range import PLANT_CHANGE_LIMIT, SAT_FRAC_LIMIT, plant_change
from .margins import MARGIN_GRID
from .plant import neglected, operating_point
from .poles import POLE_DEGREE_MAX, UNSTABLE_RATE
from .types import (
    INPUT_UNITS,
    INPUTS,
    OUTPUT_UNITS,
    OUTPUTS,
    WHERE_INPUT,
    Analysis,
    FrequencyResponse,
    LaneAnalysis,
    LinearRange,
    Margins,
    OperatingPoint,
)

__all__ = [
    "DEFAULT_POINTS", "INPUTS", "INPUT_UNITS", "MARGIN_GRID", "MAX_FREQUENCIES", "MAX_REQUEST_FREQUENCIES", "OUTPUTS",
    "OUTPUT_UNITS", "PLANT_CHANGE_LIMIT", "POLE_DEGREE_MAX", "SAT_FRAC_LIMIT", "UNSTABLE_RATE", "WHERE_INPUT",
    "Analysis", "FrequencyResponse", "LaneAnalysis", "LinearRange", "Margins", "OperatingPoint", "analyze",
    "default_omega", "neglected", "operating_point", "plant_change", "preload",
]
