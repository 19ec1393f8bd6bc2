/* Reference trajectory of models/tpm.xml from the MuJoCo 2.2.2 C API.
 *
 * usage: step_tpm MODEL.xml LAW [q1 q2 q3 qd1 qd2 qd3]
 *   LAW  "pd"   : tau = qfrc_bias + KP (q_ref(t) - q) - KD qd, clamped to +-250 N m,
 *                 q_ref = nominal + AMP * tri(t) (a 1 s triangle wave, exact arithmetic);
 *        "zero" : tau = 0 (the robot collapses into its joint limits).
 *   The initial state comes from argv, or six numbers on stdin if argv has none.
 * Prints one line per step, "k t q1 q2 q3 qd1 qd2 qd3" with %.17g, for 2 s (2000 steps).
 * tests/py/test_model_mj.py repeats the same law in Python mujoco and compares.
 * Only + - * / and fabs/floor (exact) are used in the law, so both sides round alike;
 * build with -ffp-contract=off so the compiler fuses nothing.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#define NSTEP 2000
#define TAU_MAX 250.0

static const double KP[3] = {400.0, 300.0, 300.0};
static const double KD[3] = {40.0, 30.0, 30.0};
static const double AMP[3] = {0.05, -0.1, 0.08};

/* triangle wave in [-1, 1], period 1 s */
static double tri(double t) {
    double f = t - floor(t);
    return 4.0 * fabs(f - 0.5) - 1.0;
}

int main(int argc, char **argv) {
    char err[1000] = "";
    double x0[6];
    if (argc != 3 && argc != 9) {
        fprintf(stderr, "usage: %s MODEL.xml pd|zero [q1 q2 q3 qd1 qd2 qd3]\n", argv[0]);
        return 2;
    }
    int pd = strcmp(argv[2], "pd") == 0;
    if (!pd && strcmp(argv[2], "zero") != 0) {
        fprintf(stderr, "unknown law '%s'\n", argv[2]);
        return 2;
    }
    for (int i = 0; i < 6; i++) {
        if (argc == 9) {
            x0[i] = strtod(argv[3 + i], NULL);
        } else if (scanf("%lf", &x0[i]) != 1) {
            fprintf(stderr, "need 6 numbers on stdin\n");
            return 2;
        }
    }
    mjModel *m = mj_loadXML(argv[1], NULL, err, sizeof err);
    if (!m) {
        fprintf(stderr, "load error: %s\n", err);
        return 1;
    }
    mjData *d = mj_makeData(m);
    int key = mj_name2id(m, mjOBJ_KEY, "nominal");
    if (key < 0 || m->nq != 3 || m->nu != 3) {
        fprintf(stderr, "model lacks keyframe 'nominal' or is not 3-dof\n");
        return 1;
    }
    const double *qnom = m->key_qpos + key * m->nq;
    for (int i = 0; i < 3; i++) {
        d->qpos[i] = x0[i];
        d->qvel[i] = x0[3 + i];
    }
    for (int k = 0; k < NSTEP; k++) {
        mj_forward(m, d);   /* qfrc_bias of the current state */
        for (int i = 0; i < 3; i++) {
            double u = 0.0;
            if (pd) {
                double qref = qnom[i] + AMP[i] * tri(d->time);
                u = d->qfrc_bias[i] + KP[i] * (qref - d->qpos[i]) - KD[i] * d->qvel[i];
                if (u > TAU_MAX) u = TAU_MAX;
                if (u < -TAU_MAX) u = -TAU_MAX;
            }
            d->ctrl[i] = u;
        }
        mj_step(m, d);
        printf("%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", k + 1, d->time,
               d->qpos[0], d->qpos[1], d->qpos[2], d->qvel[0], d->qvel[1], d->qvel[2]);
    }
    mj_deleteData(d);
    mj_deleteModel(m);
    return 0;
}
