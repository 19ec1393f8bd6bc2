#include "bc_alip.h"

void bc_alip_discretize(real_t m, real_t g, real_t z, real_t dt, bc_disc_t disc,
                        bc_alip_t *o) {
    real_t mz = m * z;
    real_t w = bc_sqrt(g / z);
    o->m = m; o->z = z; o->omega = w; o->dt = dt;
    if (disc == BC_DISC_EULER) {
        /* A = [[0, 1/mz], [mg, 0]], A^2 = w^2 I. Ad = I + dt A + dt^2/2 A^2,
         * Bd = (dt I + dt^2/2 A) B with B = [[-1/mz, 0], [0, 1]]. */
        real_t h2 = BC_R(0.5) * dt * dt;
        o->ad[0][0] = BC_R(1.0) + h2 * w * w;
        o->ad[0][1] = dt / mz;
        o->ad[1][0] = dt * m * g;
        o->ad[1][1] = BC_R(1.0) + h2 * w * w;
        o->bd[0][0] = -dt / mz;
        o->bd[0][1] = h2 / mz;
        o->bd[1][0] = -h2 * m * g / mz;
        o->bd[1][1] = dt;
    } else {
        /* expm(A t) = [[ch, sh/(mz w)], [mz w sh, ch]];
         * int_0^dt expm(A t) dt = [[sh/w, (ch-1)/(mz w^2)], [mz (ch-1), sh/w]]. */
        real_t ch = bc_cosh(w * dt), sh = bc_sinh(w * dt);
        real_t i00 = sh / w, i01 = (ch - BC_R(1.0)) / (mz * w * w);
        real_t i10 = mz * (ch - BC_R(1.0)), i11 = sh / w;
        o->ad[0][0] = ch;
        o->ad[0][1] = sh / (mz * w);
        o->ad[1][0] = mz * w * sh;
        o->ad[1][1] = ch;
        o->bd[0][0] = -i00 / mz;
        o->bd[0][1] = i01;
        o->bd[1][0] = -i10 / mz;
        o->bd[1][1] = i11;
    }
}

void bc_alip_predict(const bc_alip_t *a, const real_t s[BC_NS], const real_t v[BC_NV],
                     real_t sn[BC_NS]) {
    real_t s0 = s[0], s1 = s[1];
    sn[0] = a->ad[0][0] * s0 + a->ad[0][1] * s1 + a->bd[0][0] * v[0] + a->bd[0][1] * v[1];
    sn[1] = a->ad[1][0] * s0 + a->ad[1][1] * s1 + a->bd[1][0] * v[0] + a->bd[1][1] * v[1];
}

void bc_alip_rollout(const bc_alip_t *a, const real_t s0[BC_NS], const real_t *v, int n,
                     real_t (*s)[BC_NS]) {
    /* The matrices in locals: the stores into s could alias them (all real_t). */
    const real_t a00 = a->ad[0][0], a01 = a->ad[0][1], a10 = a->ad[1][0], a11 = a->ad[1][1];
    const real_t b00 = a->bd[0][0], b01 = a->bd[0][1], b10 = a->bd[1][0], b11 = a->bd[1][1];
    real_t x = s0[0], l = s0[1];
    int k;
    s[0][0] = x; s[0][1] = l;
    for (k = 0; k < n; k++) {
        const real_t xn = a00 * x + a01 * l + b00 * v[2 * k] + b01 * v[2 * k + 1];
        l = a10 * x + a11 * l + b10 * v[2 * k] + b11 * v[2 * k + 1];
        x = xn;
        s[k + 1][0] = x; s[k + 1][1] = l;
    }
}

void bc_alip_from_kin(const bc_kin_t *k, real_t s[BC_NS]) {
    s[0] = k->com[0];
    s[1] = k->l_ankle;
}
