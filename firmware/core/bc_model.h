/* Triple-pendulum model (TPM) of the sagittal biped: analytic kinematics and dynamics.
 * Conventions (STYLEGUIDE.md): q relative joint angles, CCW in the x-z plane; absolute
 * link angles theta = T q with T lower-triangular ones; angular momenta about +y. */
#ifndef BC_MODEL_H
#define BC_MODEL_H
#include "bc_types.h"

typedef struct {
    real_t len[BC_NQ];     /* (3) link lengths shank, thigh, torso (m) */
    real_t mass[BC_NQ];    /* (3) point masses at link midpoints (kg) */
    real_t inertia[BC_NQ]; /* (3) rotational inertia about y of each link (kg m^2) */
    real_t g;              /* gravity (m/s^2) */
} bc_model_t;

/* Defaults of SPEC section 2. */
void bc_model_default(bc_model_t *m);
real_t bc_model_total_mass(const bc_model_t *m);

/* Everything the tick needs from one joint state, evaluated once. */
typedef struct {
    real_t th[BC_NQ];      /* (3) absolute link angles (rad) */
    real_t thd[BC_NQ];     /* (3) absolute link rates (rad/s) */
    real_t pc[BC_NQ][2];   /* (3 x 2) link COM positions (x, z) (m) */
    real_t com[2];         /* (2) whole-body COM (x, z) (m), relative to the ankle */
    real_t comd[2];        /* (2) COM velocity (m/s) */
    real_t jc[2][BC_NQ];   /* (2 x 3) COM Jacobian d com / d q (m/rad) */
    real_t jcdqd[2];       /* (2) Jc_dot q_dot (m/s^2) */
    real_t d[BC_NQ][BC_NQ];/* (3 x 3) mass matrix D(q) (kg m^2) */
    real_t h[BC_NQ];       /* (3) bias H = C(q,qd) qd + G(q) (N m) */
    real_t lc;             /* centroidal angular momentum about +y (kg m^2/s) */
    real_t al[BC_NQ];      /* (3) its Jacobian d L_c / d qd (kg m^2) */
    real_t aldqd;          /* A_L_dot q_dot (kg m^2/s^2) */
    real_t l_ankle;        /* angular momentum about the ankle, +y (kg m^2/s) */
    real_t knee[2];        /* (2) knee position (m) */
    real_t hip[2];         /* (2) hip position (m) */
    real_t head[2];        /* (2) top of the torso (m) */
} bc_kin_t;

/* Fill kin from q (3, rad) and qd (3, rad/s). */
void bc_model_eval(const bc_model_t *m, const real_t q[BC_NQ], const real_t qd[BC_NQ],
                   bc_kin_t *kin);

/* Nominal posture for a COM height h (m), torso vertical, COM above the ankle, knee
 * forward. Newton iterations on (q1, q2) from the nominal guess; returns BC_OK or
 * BC_ERR_MAXITER if it did not converge (h out of reach). */
int bc_model_stance(const bc_model_t *m, real_t h, real_t q_out[BC_NQ]);
#endif
