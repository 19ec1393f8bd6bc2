/* CAN frame packing; layouts and scaling are drawn in bc_msg.h and defined by can/tpm.dbc. */
#include "bc_msg.h"

#define BC_MSG_NMOTOR_OK(m) ((m) >= 1 && (m) <= BC_MSG_N_MOTORS)

const char *bc_msg_err_str(int err) {
    switch (err) {
    case BC_ERR_MSG_DLC: return "wrong CAN data length";
    case BC_ERR_MSG_ID: return "CAN ID does not match the frame";
    case BC_ERR_MSG_SPECIAL: return "special frame where a command was expected";
    case BC_ERR_MSG_RANGE: return "field out of range";
    default: return bc_err_str(err);
    }
}

void bc_msg_cfg_default(bc_msg_cfg_t *cfg) {
    static const bc_msg_cfg_t def = BC_MSG_CFG_DEFAULT;
    if (cfg) *cfg = def;
}

static int range_ok(const bc_msg_range_t *r) {
    return bc_isfinite(r->min) && bc_isfinite(r->max) && r->min < r->max;
}

int bc_msg_cfg_check(const bc_msg_cfg_t *cfg) {
    int m;
    if (!cfg) return BC_ERR_ARG;
    for (m = 0; m < BC_MSG_N_MOTORS; m++) {
        const bc_msg_mit_cfg_t *c = &cfg->motor[m];
        if (!range_ok(&c->p) || !range_ok(&c->v) || !range_ok(&c->kp) || !range_ok(&c->kd)
            || !range_ok(&c->t)) return BC_ERR_CONFIG;
    }
    if (!range_ok(&cfg->h_ref) || !range_ok(&cfg->torso_ref)) return BC_ERR_CONFIG;
    return BC_OK;
}

/* scale = (max - min)/(2^bits - 1), computed as cantools' DBC scale is (same IEEE double). */
static real_t range_scale(const bc_msg_range_t *r, int bits) {
    return (r->max - r->min) / (real_t)((1ul << bits) - 1ul);
}

uint32_t bc_msg_quantise(const bc_msg_range_t *r, int bits, uint32_t max_count, real_t x) {
    const uint32_t n = (uint32_t)((1ul << bits) - 1ul);
    real_t y = (bc_clamp(x, r->min, r->max) - r->min) / range_scale(r, bits);
    uint32_t c;
    real_t d;
    if (!(y >= BC_R(0.0))) y = BC_R(0.0);  /* also catches NaN from a bad range */
    if (y > (real_t)n) y = (real_t)n;
    c = (uint32_t)y;                        /* floor, y >= 0 */
    d = y - (real_t)c;
    if (d > BC_R(0.5) || (d == BC_R(0.5) && (c & 1u))) c++;  /* half to even, as Python */
    if (c > n) c = n;
    if (c > max_count) c = max_count;
    return c;
}

real_t bc_msg_dequantise(const bc_msg_range_t *r, int bits, uint32_t count) {
    return (real_t)count * range_scale(r, bits) + r->min;  /* cantools: raw*scale + offset */
}

bc_msg_special_t bc_msg_special_kind(const bc_can_frame_t *in) {
    int i;
    if (!in || in->dlc != 8) return BC_MSG_SPECIAL_NONE;
    for (i = 0; i < 7; i++) {
        if (in->data[i] != 0xFFu) return BC_MSG_SPECIAL_NONE;
    }
    switch (in->data[7]) {
    case 0xFC: return BC_MSG_SPECIAL_ENTER;
    case 0xFD: return BC_MSG_SPECIAL_EXIT;
    case 0xFE: return BC_MSG_SPECIAL_ZERO;
    default: return BC_MSG_SPECIAL_NONE;
    }
}

static void frame_clear(bc_can_frame_t *f, uint32_t id, uint8_t dlc) {
    int i;
    f->id = id;
    f->dlc = dlc;
    for (i = 0; i < 8; i++) f->data[i] = 0;
}

int bc_msg_pack_special(int motor, bc_msg_special_t kind, bc_can_frame_t *out) {
    int i;
    if (!out) return BC_ERR_ARG;
    if (!BC_MSG_NMOTOR_OK(motor)) return BC_ERR_MSG_RANGE;
    if (kind != BC_MSG_SPECIAL_ENTER && kind != BC_MSG_SPECIAL_EXIT
        && kind != BC_MSG_SPECIAL_ZERO) return BC_ERR_ARG;
    frame_clear(out, BC_MSG_ID_CMD(motor), BC_MSG_DLC_CMD);
    for (i = 0; i < 7; i++) out->data[i] = 0xFFu;
    out->data[7] = (uint8_t)kind;
    return BC_OK;
}

int bc_msg_pack_cmd(const bc_msg_cfg_t *cfg, int motor, const bc_msg_cmd_t *cmd,
                    bc_can_frame_t *out) {
    const bc_msg_mit_cfg_t *c;
    bc_can_frame_t f;
    uint32_t p, v, kp, kd, t;
    if (!cfg || !cmd || !out) return BC_ERR_ARG;
    if (!BC_MSG_NMOTOR_OK(motor)) return BC_ERR_MSG_RANGE;
    if (!bc_isfinite(cmd->p_des) || !bc_isfinite(cmd->v_des) || !bc_isfinite(cmd->kp)
        || !bc_isfinite(cmd->kd) || !bc_isfinite(cmd->t_ff)) return BC_ERR_NUMERIC;
    c = &cfg->motor[motor - 1];
    p = bc_msg_quantise(&c->p, 16, BC_MSG_P_CMD_MAX_COUNT, cmd->p_des);
    v = bc_msg_quantise(&c->v, 12, 0xFFFu, cmd->v_des);
    kp = bc_msg_quantise(&c->kp, 12, 0xFFFu, cmd->kp);
    kd = bc_msg_quantise(&c->kd, 12, 0xFFFu, cmd->kd);
    t = bc_msg_quantise(&c->t, 12, 0xFFFu, cmd->t_ff);
    frame_clear(&f, BC_MSG_ID_CMD(motor), BC_MSG_DLC_CMD);
    f.data[0] = (uint8_t)(p >> 8);
    f.data[1] = (uint8_t)(p & 0xFFu);
    f.data[2] = (uint8_t)(v >> 4);
    f.data[3] = (uint8_t)(((v & 0xFu) << 4) | (kp >> 8));
    f.data[4] = (uint8_t)(kp & 0xFFu);
    f.data[5] = (uint8_t)(kd >> 4);
    f.data[6] = (uint8_t)(((kd & 0xFu) << 4) | (t >> 8));
    f.data[7] = (uint8_t)(t & 0xFFu);
    /* Unreachable while p <= 0xFFFE; kept so a changed clamp cannot silently collide. */
    if (bc_msg_special_kind(&f) != BC_MSG_SPECIAL_NONE) return BC_ERR_MSG_SPECIAL;
    *out = f;
    return BC_OK;
}

int bc_msg_unpack_cmd(const bc_msg_cfg_t *cfg, const bc_can_frame_t *in, int *motor,
                      bc_msg_cmd_t *cmd) {
    const bc_msg_mit_cfg_t *c;
    const uint8_t *d;
    int m;
    if (!cfg || !in || !motor || !cmd) return BC_ERR_ARG;
    if (in->dlc != BC_MSG_DLC_CMD) return BC_ERR_MSG_DLC;
    if (in->id < BC_MSG_ID_CMD(1) || in->id > BC_MSG_ID_CMD(BC_MSG_N_MOTORS)) return BC_ERR_MSG_ID;
    if (bc_msg_special_kind(in) != BC_MSG_SPECIAL_NONE) return BC_ERR_MSG_SPECIAL;
    d = in->data;
    /* p_des count 0xFFFF is reserved: a damaged special frame or a foreign master. */
    if ((((uint32_t)d[0] << 8) | d[1]) > BC_MSG_P_CMD_MAX_COUNT) return BC_ERR_MSG_RANGE;
    m = (int)in->id;
    c = &cfg->motor[m - 1];
    cmd->p_des = bc_msg_dequantise(&c->p, 16, ((uint32_t)d[0] << 8) | d[1]);
    cmd->v_des = bc_msg_dequantise(&c->v, 12, ((uint32_t)d[2] << 4) | ((uint32_t)d[3] >> 4));
    cmd->kp = bc_msg_dequantise(&c->kp, 12, (((uint32_t)d[3] & 0xFu) << 8) | d[4]);
    cmd->kd = bc_msg_dequantise(&c->kd, 12, ((uint32_t)d[5] << 4) | ((uint32_t)d[6] >> 4));
    cmd->t_ff = bc_msg_dequantise(&c->t, 12, (((uint32_t)d[6] & 0xFu) << 8) | d[7]);
    *motor = m;
    return BC_OK;
}

int bc_msg_pack_reply(const bc_msg_cfg_t *cfg, const bc_msg_reply_t *reply,
                      bc_can_frame_t *out) {
    const bc_msg_mit_cfg_t *c;
    uint32_t p, v, t;
    if (!cfg || !reply || !out) return BC_ERR_ARG;
    if (!BC_MSG_NMOTOR_OK(reply->motor)) return BC_ERR_MSG_RANGE;
    if (!bc_isfinite(reply->p) || !bc_isfinite(reply->v) || !bc_isfinite(reply->t))
        return BC_ERR_NUMERIC;
    c = &cfg->motor[reply->motor - 1];
    p = bc_msg_quantise(&c->p, 16, 0xFFFFu, reply->p);
    v = bc_msg_quantise(&c->v, 12, 0xFFFu, reply->v);
    t = bc_msg_quantise(&c->t, 12, 0xFFFu, reply->t);
    frame_clear(out, BC_MSG_ID_REPLY(reply->motor), BC_MSG_DLC_REPLY);
    out->data[0] = (uint8_t)reply->motor;
    out->data[1] = (uint8_t)(p >> 8);
    out->data[2] = (uint8_t)(p & 0xFFu);
    out->data[3] = (uint8_t)(v >> 4);
    out->data[4] = (uint8_t)(((v & 0xFu) << 4) | (t >> 8));
    out->data[5] = (uint8_t)(t & 0xFFu);
    return BC_OK;
}

int bc_msg_unpack_reply(const bc_msg_cfg_t *cfg, const bc_can_frame_t *in,
                        bc_msg_reply_t *reply) {
    const bc_msg_mit_cfg_t *c;
    const uint8_t *d;
    int m;
    if (!cfg || !in || !reply) return BC_ERR_ARG;
    if (in->dlc != BC_MSG_DLC_REPLY) return BC_ERR_MSG_DLC;
    if (in->id != BC_MSG_ID_REPLY_STOCK
        && (in->id < BC_MSG_ID_REPLY(1) || in->id > BC_MSG_ID_REPLY(BC_MSG_N_MOTORS)))
        return BC_ERR_MSG_ID;
    d = in->data;
    m = (int)d[0];
    /* Byte 0 must be 1..3, and on our IDs equal to the ID's motor (DBC range [m|m]). */
    if (!BC_MSG_NMOTOR_OK(m)) return BC_ERR_MSG_RANGE;
    if (in->id != BC_MSG_ID_REPLY_STOCK && in->id != BC_MSG_ID_REPLY(m)) return BC_ERR_MSG_RANGE;
    c = &cfg->motor[m - 1];
    reply->motor = m;
    reply->p = bc_msg_dequantise(&c->p, 16, ((uint32_t)d[1] << 8) | d[2]);
    reply->v = bc_msg_dequantise(&c->v, 12, ((uint32_t)d[3] << 4) | ((uint32_t)d[4] >> 4));
    reply->t = bc_msg_dequantise(&c->t, 12, (((uint32_t)d[4] & 0xFu) << 8) | d[5]);
    return BC_OK;
}

int bc_msg_pack_ref(const bc_msg_cfg_t *cfg, const bc_msg_ref_t *ref, bc_can_frame_t *out) {
    uint32_t h, th;
    if (!cfg || !ref || !out) return BC_ERR_ARG;
    if (!bc_isfinite(ref->h_ref) || !bc_isfinite(ref->torso_ref)) return BC_ERR_NUMERIC;
    if (ref->mode_request > BC_MSG_REQ_MAX) return BC_ERR_MSG_RANGE;
    h = bc_msg_quantise(&cfg->h_ref, 16, 0xFFFFu, ref->h_ref);
    th = bc_msg_quantise(&cfg->torso_ref, 16, 0xFFFFu, ref->torso_ref);
    frame_clear(out, BC_MSG_ID_REF, BC_MSG_DLC_REF);
    out->data[0] = (uint8_t)(h >> 8);
    out->data[1] = (uint8_t)(h & 0xFFu);
    out->data[2] = (uint8_t)(th >> 8);
    out->data[3] = (uint8_t)(th & 0xFFu);
    out->data[4] = ref->mode_request;
    out->data[5] = 0;  /* reserved */
    out->data[6] = (uint8_t)(ref->seq >> 8);
    out->data[7] = (uint8_t)(ref->seq & 0xFFu);
    return BC_OK;
}

int bc_msg_unpack_ref(const bc_msg_cfg_t *cfg, const bc_can_frame_t *in, bc_msg_ref_t *ref) {
    const uint8_t *d;
    if (!cfg || !in || !ref) return BC_ERR_ARG;
    if (in->dlc != BC_MSG_DLC_REF) return BC_ERR_MSG_DLC;
    if (in->id != BC_MSG_ID_REF) return BC_ERR_MSG_ID;
    d = in->data;
    if (d[4] > BC_MSG_REQ_MAX) return BC_ERR_MSG_RANGE;  /* before writing: no state change */
    ref->h_ref = bc_msg_dequantise(&cfg->h_ref, 16, ((uint32_t)d[0] << 8) | d[1]);
    ref->torso_ref = bc_msg_dequantise(&cfg->torso_ref, 16, ((uint32_t)d[2] << 8) | d[3]);
    ref->mode_request = d[4];
    ref->seq = (uint16_t)(((uint32_t)d[6] << 8) | d[7]);
    return BC_OK;
}

int bc_msg_pack_status(const bc_msg_status_t *st, bc_can_frame_t *out) {
    uint32_t f;
    if (!st || !out) return BC_ERR_ARG;
    f = st->faults & 0xFFFFFFu;
    frame_clear(out, BC_MSG_ID_STATUS, BC_MSG_DLC_STATUS);
    out->data[0] = st->mode;
    out->data[1] = (uint8_t)st->mpc_code;  /* two's complement, modulo 256 */
    out->data[2] = (uint8_t)(st->mpc_iters > 255u ? 255u : st->mpc_iters);
    out->data[3] = (uint8_t)(f >> 16);
    out->data[4] = (uint8_t)((f >> 8) & 0xFFu);
    out->data[5] = (uint8_t)(f & 0xFFu);
    out->data[6] = (uint8_t)(st->seq >> 8);
    out->data[7] = (uint8_t)(st->seq & 0xFFu);
    return BC_OK;
}

int bc_msg_unpack_status(const bc_can_frame_t *in, bc_msg_status_t *st) {
    const uint8_t *d;
    if (!in || !st) return BC_ERR_ARG;
    if (in->dlc != BC_MSG_DLC_STATUS) return BC_ERR_MSG_DLC;
    if (in->id != BC_MSG_ID_STATUS) return BC_ERR_MSG_ID;
    d = in->data;
    st->mode = d[0];
    st->mpc_code = (int8_t)(d[1] >= 128u ? (int)d[1] - 256 : (int)d[1]);
    st->mpc_iters = d[2];
    st->faults = ((uint32_t)d[3] << 16) | ((uint32_t)d[4] << 8) | d[5];
    st->seq = (uint16_t)(((uint32_t)d[6] << 8) | d[7]);
    return BC_OK;
}
