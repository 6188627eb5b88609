/* The C1 closed loop of bench_engine.py in plain C: the yardstick the core's issue names ("a compiled C loop
 * takes about 1.0 ms here"). One ADRC lane (forward-Euler ESO, three states), ode5 over each sample with u
 * held, glibc's sin, exact sign() friction; it records q and sums IAE and ISE. bench_engine.py compiles it with
 * the system's C compiler (cc -O2), feeds it pm1r's packed constants and checks its q against pm1r's. */
#include <math.h>

static double accel(double qm, double dqm, double u, const double *c) {
    /* c: kv, beta, gamma, delta, eta (qm'' per volt, per qm', per sign(qm'), per sin(eta qm)) */
    double coulomb = dqm > 0.0 ? 1.0 : (dqm < 0.0 ? -1.0 : 0.0);
    return c[0] * u + c[1] * dqm - c[2] * coulomb - c[3] * sin(c[4] * qm);
}

double c1_loop(int n, double ts, const double *c, const double *A, const double *B, const double *ref,
               const double *phi, const double *gam, const double *lp, double kp, double kd, double bh,
               double umax, double outg, double *q_out, double *ise_out) {
    double qm = 0.0, dqm = 0.0, x[3] = {0.0, 0.0, 0.0}, iae = 0.0, ise = 0.0;
    for (int i = 0; i < n; i++) {
        double q = outg * qm, y = q;
        double r = ref[i], dr = ref[n + i], ddr = ref[2 * n + i];
        double e = r - y;
        double u_cmd = (ddr + kp * e + kd * (dr - x[1]) - x[2]) / bh;
        double u = u_cmd > umax ? umax : (u_cmd < -umax ? -umax : u_cmd);
        double innov = y - x[0], nx[3];
        for (int j = 0; j < 3; j++)
            nx[j] = gam[j] * u + lp[j] * innov + phi[3 * j] * x[0] + phi[3 * j + 1] * x[1] + phi[3 * j + 2] * x[2];
        for (int j = 0; j < 3; j++) x[j] = nx[j];
        q_out[i] = q;
        iae += fabs(e) * ts;
        ise += u * u * ts;
        double k0[6], k1[6];
        for (int s = 0; s < 6; s++) {
            double s0 = qm, s1 = dqm;
            for (int m = 0; m < s; m++) {
                s0 += ts * A[6 * s + m] * k0[m];
                s1 += ts * A[6 * s + m] * k1[m];
            }
            k0[s] = s1;
            k1[s] = accel(s0, s1, u, c);
        }
        for (int s = 0; s < 6; s++) {
            qm += ts * B[s] * k0[s];
            dqm += ts * B[s] * k1[s];
        }
    }
    *ise_out = ise;
    return iae;
}
