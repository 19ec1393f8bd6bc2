#include "bc_model.h"

void bc_model_default(bc_model_t *m) {
    m->len[0] = BC_R(0.5); m->len[1] = BC_R(0.5); m->len[2] = BC_R(0.6);
    m->mass[0] = BC_R(5.0); m->mass[1] = BC_R(5.0); m->mass[2] = BC_R(30.0);
    m->inertia[0] = m->inertia[1] = m->inertia[2] = BC_R(1e-6);
    m->g = BC_R(9.81);
}

real_t bc_model_total_mass(const bc_model_t *m) {
    return m->mass[0] + m->mass[1] + m->mass[2];
}

void bc_model_eval(const bc_model_t *m, const real_t q[BC_NQ], const real_t qd[BC_NQ],
                   bc_kin_t *k) {
    real_t c[BC_NQ], s[BC_NQ];
    /* Per link i: Jacobian wrt theta (2 x 3) and acceleration bias at thdd = 0. */
    real_t jth[BC_NQ][2][BC_NQ];
    real_t bias[BC_NQ][2];
    real_t jq[BC_NQ][2][BC_NQ];
    real_t mt = bc_model_total_mass(m);
    int i, j, a, b;

    k->th[0] = q[0];
    k->th[1] = q[0] + q[1];
    k->th[2] = q[0] + q[1] + q[2];
    k->thd[0] = qd[0];
    k->thd[1] = qd[0] + qd[1];
    k->thd[2] = qd[0] + qd[1] + qd[2];
    for (i = 0; i < BC_NQ; i++) { c[i] = bc_cos(k->th[i]); s[i] = bc_sin(k->th[i]); }

    for (i = 0; i < BC_NQ; i++) {
        real_t px = BC_R(0.0), pz = BC_R(0.0);
        bias[i][0] = bias[i][1] = BC_R(0.0);
        for (j = 0; j < BC_NQ; j++) {
            /* Lever of link j on link i's COM: full length for j < i, half for j = i. */
            real_t aij = j < i ? m->len[j] : (j == i ? BC_R(0.5) * m->len[j] : BC_R(0.0));
            px += aij * c[j];
            pz += aij * s[j];
            jth[i][0][j] = -aij * s[j];
            jth[i][1][j] = aij * c[j];
            bias[i][0] -= aij * c[j] * k->thd[j] * k->thd[j];
            bias[i][1] -= aij * s[j] * k->thd[j] * k->thd[j];
        }
        k->pc[i][0] = px;
        k->pc[i][1] = pz;
        /* d/dq_a = sum over theta_j with j >= a (theta = T q). */
        for (a = 0; a < 2; a++) {
            real_t acc = BC_R(0.0);
            for (j = BC_NQ - 1; j >= 0; j--) { acc += jth[i][a][j]; jq[i][a][j] = acc; }
        }
    }
    k->knee[0] = m->len[0] * c[0];
    k->knee[1] = m->len[0] * s[0];
    k->hip[0] = k->knee[0] + m->len[1] * c[1];
    k->hip[1] = k->knee[1] + m->len[1] * s[1];
    k->head[0] = k->hip[0] + m->len[2] * c[2];
    k->head[1] = k->hip[1] + m->len[2] * s[2];

    for (a = 0; a < 2; a++) {
        k->com[a] = BC_R(0.0);
        k->comd[a] = BC_R(0.0);
        k->jcdqd[a] = BC_R(0.0);
        for (j = 0; j < BC_NQ; j++) k->jc[a][j] = BC_R(0.0);
        for (i = 0; i < BC_NQ; i++) {
            real_t w = m->mass[i] / mt;
            k->com[a] += w * k->pc[i][a];
            k->jcdqd[a] += w * bias[i][a];
            for (j = 0; j < BC_NQ; j++) k->jc[a][j] += w * jq[i][a][j];
        }
        for (j = 0; j < BC_NQ; j++) k->comd[a] += k->jc[a][j] * qd[j];
    }

    /* D = sum m_i J_i^T J_i + sum I_i T_i^T T_i;  H = sum m_i J_i^T (bias_i + g z). */
    for (a = 0; a < BC_NQ; a++) {
        for (b = 0; b < BC_NQ; b++) {
            real_t sum = BC_R(0.0);
            for (i = 0; i < BC_NQ; i++) {
                sum += m->mass[i] * (jq[i][0][a] * jq[i][0][b] + jq[i][1][a] * jq[i][1][b]);
                /* T_i has ones in columns 0..i. */
                if (a <= i && b <= i) sum += m->inertia[i];
            }
            k->d[a][b] = sum;
        }
        k->h[a] = BC_R(0.0);
        for (i = 0; i < BC_NQ; i++)
            k->h[a] += m->mass[i] * (jq[i][0][a] * bias[i][0] + jq[i][1][a] * (bias[i][1] + m->g));
    }

    /* Centroidal momentum about +y: sum m_i [(z_i - z_c) xd_i - (x_i - x_c) zd_i]
     * - sum I_i thd_i (CCW rates are clockwise-negative about +y). */
    k->lc = BC_R(0.0);
    k->aldqd = BC_R(0.0);
    for (j = 0; j < BC_NQ; j++) k->al[j] = BC_R(0.0);
    for (i = 0; i < BC_NQ; i++) {
        real_t dz = k->pc[i][1] - k->com[1];
        real_t dx = k->pc[i][0] - k->com[0];
        for (j = 0; j < BC_NQ; j++) {
            k->al[j] += m->mass[i] * (dz * jq[i][0][j] - dx * jq[i][1][j]);
            if (j <= i) k->al[j] -= m->inertia[i];
        }
        k->aldqd += m->mass[i] * (dz * bias[i][0] - dx * bias[i][1]);
    }
    for (j = 0; j < BC_NQ; j++) k->lc += k->al[j] * qd[j];
    k->l_ankle = k->lc + mt * (k->com[1] * k->comd[0] - k->com[0] * k->comd[1]);
}

int bc_model_stance(const bc_model_t *m, real_t h, real_t q_out[BC_NQ]) {
    /* Unknowns (q1, q2); q3 = pi/2 - q1 - q2 keeps the torso vertical. */
    real_t x0 = BC_R(0.9381), x1 = BC_R(1.3837);
    const real_t half_pi = BC_R(1.5707963267948966);
    bc_kin_t k;
    real_t zero[BC_NQ] = { BC_R(0.0), BC_R(0.0), BC_R(0.0) };
    int it;
    for (it = 0; it < 30; it++) {
        real_t q[BC_NQ], r0, r1, a00, a01, a10, a11, det;
        q[0] = x0; q[1] = x1; q[2] = half_pi - x0 - x1;
        bc_model_eval(m, q, zero, &k);
        r0 = k.com[0];
        r1 = k.com[1] - h;
        if (bc_fabs(r0) + bc_fabs(r1) < BC_R(100.0) * BC_EPS) {
            q_out[0] = q[0]; q_out[1] = q[1]; q_out[2] = q[2];
            return BC_OK;
        }
        /* d com / d(q1,q2) with q3 = pi/2 - q1 - q2. */
        a00 = k.jc[0][0] - k.jc[0][2]; a01 = k.jc[0][1] - k.jc[0][2];
        a10 = k.jc[1][0] - k.jc[1][2]; a11 = k.jc[1][1] - k.jc[1][2];
        det = a00 * a11 - a01 * a10;
        if (bc_fabs(det) < BC_R(1e-9)) break;
        x0 -= (a11 * r0 - a01 * r1) / det;
        x1 -= (-a10 * r0 + a00 * r1) / det;
        if (x1 < BC_R(0.05)) x1 = BC_R(0.05);  /* stay on the knee-forward branch */
    }
    q_out[0] = x0; q_out[1] = x1; q_out[2] = half_pi - x0 - x1;
    return BC_ERR_MAXITER;
}
