/* ALIP model (Gong & Grizzle), SPEC section 3: state s = [x_c (m), L (kg m^2/s)] about
 * the ankle, input v = [L_c (kg m^2/s), u_a (N m)], both about +y:
 *   xc_dot = (L - L_c) / (m z),   L_dot = m g x_c + u_a. */
#ifndef BC_ALIP_H
#define BC_ALIP_H
#include "bc_types.h"
#include "bc_model.h"

typedef enum { BC_DISC_ZOH = 0, BC_DISC_EULER = 1 } bc_disc_t;

typedef struct {
    real_t ad[BC_NS][BC_NS]; /* (2 x 2) discrete state matrix */
    real_t bd[BC_NS][BC_NV]; /* (2 x 2) discrete input matrix */
    real_t m;                /* total mass (kg) */
    real_t z;                /* constant COM height of the prediction (m) */
    real_t omega;            /* sqrt(g / z) (1/s) */
    real_t dt;               /* window length (s) */
} bc_alip_t;

/* Discretise for height z (m) and window dt (s): exact zero-order hold, or the seed's
 * modified Euler step (its algorithm 5, which for a linear system is the 2nd-order
 * Taylor map). */
void bc_alip_discretize(real_t m, real_t g, real_t z, real_t dt, bc_disc_t disc,
                        bc_alip_t *out);
/* s_next = Ad s + Bd v. */
void bc_alip_predict(const bc_alip_t *a, const real_t s[BC_NS], const real_t v[BC_NV],
                     real_t s_next[BC_NS]);
/* s_0 = s0, s_{k+1} = Ad s_k + Bd v_k for k < n: states (n+1 x 2) of inputs v (n x 2,
 * row-major); the same arithmetic as bc_alip_predict. */
void bc_alip_rollout(const bc_alip_t *a, const real_t s0[BC_NS], const real_t *v, int n,
                     real_t (*s)[BC_NS]);
/* ALIP state from the evaluated TPM: x_c (relative to the ankle) and L about the ankle. */
void bc_alip_from_kin(const bc_kin_t *k, real_t s[BC_NS]);
#endif
