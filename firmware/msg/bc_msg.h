/* CAN frame packing (SPEC section 7): the MIT "mini cheetah" motor protocol for the three joint
 * motors, plus the reference/mode and status frames of the controller.
 *
 * can/tpm.dbc is the source of truth for these layouts; cantools packs the same frames on
 * the Python side, and tests/vectors/can_vectors.json (made from the DBC) proves that both
 * give the same bytes. LCM messages use the lcm-gen C code (lcm/tpm/, one .lcm per type),
 * not this module.
 *
 * Bus: classic CAN, 11-bit IDs, 1 Mbit/s. All fields big-endian (Motorola), packed with
 * explicit shifts (never struct casts), so the code is endian- and padding-independent.
 *
 *   ID     name         direction          DLC
 *   0x001  command m1   controller->motor   8   (ankle)   special frames on the same ID
 *   0x002  command m2   controller->motor   8   (knee)
 *   0x003  command m3   controller->motor   8   (hip)
 *   0x011  reply m1     motor->controller   6   0x10 + motor id; byte 0 repeats the id
 *   0x012  reply m2     motor->controller   6
 *   0x013  reply m3     motor->controller   6
 *   0x020  reference    host->controller    8
 *   0x021  status       controller->host    8
 *
 * A stock MIT driver replies on ID 0 (its CAN_MASTER) with the motor id in byte 0; the
 * reply unpacker accepts that too, so the three motors are always told apart by byte 0,
 * and with our IDs also by the arbitration filter.
 *
 * Command (8 bytes), exactly Ben Katz's motor firmware layout:
 *
 *   byte |    0    |    1    |    2    |    3    |    4    |    5    |    6    |    7    |
 *   bits |p[15:8]  |p[7:0]   |v[11:4]  |v[3:0]   |kp[7:0]  |kd[11:4] |kd[3:0]  |t[7:0]   |
 *        |         |         |         |kp[11:8] |         |         |t[11:8]  |         |
 *          p_des 16           v_des 12   kp 12               kd 12      t_ff 12
 *
 * Reply (6 bytes):
 *
 *   byte |    0    |    1    |    2    |    3    |    4    |    5    |
 *   bits |id[7:0]  |p[15:8]  |p[7:0]   |v[11:4]  |v[3:0]   |t[7:0]   |
 *        |         |         |         |         |t[11:8]  |         |
 *
 * Reference (8 bytes):        Status (8 bytes):
 *   byte 0-1 h_ref   16 bit     byte 0   mode         uint8
 *   byte 2-3 torso   16 bit     byte 1   mpc_code     int8 (two's complement)
 *   byte 4   mode_request       byte 2   mpc_iters    uint8, saturated at 255
 *   byte 5   reserved (0)       byte 3-5 faults       low 24 bits of the mask
 *   byte 6-7 seq     uint16     byte 6-7 seq          uint16
 *
 * Scaling of every real field (as the DBC: scale = (max - min)/(2^bits - 1), offset = min):
 *   x_int = round_half_even((clamp(x, min, max) - min) / scale)
 * Round half to even is what cantools (Python round()) does, so in double precision C and
 * cantools agree bit for bit; in float they can differ by one count within ~1e-3 counts
 * of a tie. Ben Katz's firmware truncates instead (a bias of half a count); rounding keeps
 * the round trip within half a quantum. With the defaults a velocity count is
 * 130/4095 = 0.0317 rad/s; zero torque or velocity is not representable (2047.5 counts, sent
 * as 2048 = +0.061 N m / +0.016 rad/s).
 *
 * Special frames (on the command ID): FF FF FF FF FF FF FF FC enter motor mode, ...FD exit
 * it, ...FE set the current position as zero. Every special frame has p_des = 0xFFFF, so the
 * command packer clamps p_des to at most count 0xFFFE (12.49962 rad with the defaults): a
 * normal command can then never equal a special frame, whatever the other fields. The packer
 * still checks, and the command unpacker (motor side) reports a special frame as such. */
#ifndef BC_MSG_H
#define BC_MSG_H
#include <stdint.h>
#include "bc_types.h"

/* Error codes of this module, beyond bc_err_t (which they extend; same convention). */
enum {
    BC_ERR_MSG_DLC = -20,     /* wrong data length for the frame kind */
    BC_ERR_MSG_ID = -21,      /* CAN ID does not belong to the frame kind / motor */
    BC_ERR_MSG_SPECIAL = -22, /* a special frame where a command was expected (or would be) */
    BC_ERR_MSG_RANGE = -23    /* an integer field outside its range (motor id, mode request) */
};
/* String for any code of bc_err_t or of this module. */
const char *bc_msg_err_str(int err);

#define BC_MSG_N_MOTORS 3
#define BC_MSG_ID_CMD(m) ((uint32_t)(m))              /* motor m = 1..3 */
#define BC_MSG_ID_REPLY(m) (0x10u + (uint32_t)(m))
#define BC_MSG_ID_REPLY_STOCK 0x000u                  /* stock MIT driver reply ID */
#define BC_MSG_ID_REF 0x020u
#define BC_MSG_ID_STATUS 0x021u
#define BC_MSG_DLC_CMD 8
#define BC_MSG_DLC_REPLY 6
#define BC_MSG_DLC_REF 8
#define BC_MSG_DLC_STATUS 8
#define BC_MSG_P_CMD_MAX_COUNT 0xFFFEu  /* p_des count 0xFFFF is reserved (special frames) */

/* Mode requests in the reference frame (and tpm.reference_t.mode_request). */
#define BC_MSG_REQ_STANDBY 0
#define BC_MSG_REQ_BALANCE 1
#define BC_MSG_REQ_RESET 2  /* clear a latched fault */
#define BC_MSG_REQ_MAX 2

/* Special frame kinds: the value is the last byte of the frame. */
typedef enum {
    BC_MSG_SPECIAL_NONE = 0,
    BC_MSG_SPECIAL_ENTER = 0xFC, /* enter motor mode */
    BC_MSG_SPECIAL_EXIT = 0xFD,  /* exit motor mode */
    BC_MSG_SPECIAL_ZERO = 0xFE   /* set zero position */
} bc_msg_special_t;

/* A classic CAN frame, as the HAL sends and receives it. */
typedef struct {
    uint32_t id;      /* 11-bit identifier */
    uint8_t dlc;      /* data length 0..8 (bytes) */
    uint8_t data[8];  /* (8) payload; bytes past dlc are 0 when packed here */
} bc_can_frame_t;

typedef struct {
    real_t min, max;  /* scaling range, physical units; min < max */
} bc_msg_range_t;

/* MIT ranges of one motor, as configured in its driver. */
typedef struct {
    bc_msg_range_t p;   /* position (rad) */
    bc_msg_range_t v;   /* velocity (rad/s) */
    bc_msg_range_t kp;  /* position gain (N m/rad) */
    bc_msg_range_t kd;  /* velocity gain (N m s/rad) */
    bc_msg_range_t t;   /* torque (N m) */
} bc_msg_mit_cfg_t;

typedef struct {
    bc_msg_mit_cfg_t motor[BC_MSG_N_MOTORS];  /* (3) motors 1..3 = ankle, knee, hip */
    bc_msg_range_t h_ref;      /* reference frame: COM height (m) */
    bc_msg_range_t torso_ref;  /* reference frame: torso absolute angle (rad) */
} bc_msg_cfg_t;

/* Defaults = can/tpm.dbc. */
#define BC_MSG_MIT_CFG_DEFAULT { \
    { BC_R(-12.5), BC_R(12.5) }, { BC_R(-65.0), BC_R(65.0) }, { BC_R(0.0), BC_R(500.0) }, \
    { BC_R(0.0), BC_R(5.0) }, { BC_R(-250.0), BC_R(250.0) } }
#define BC_MSG_CFG_DEFAULT { \
    { BC_MSG_MIT_CFG_DEFAULT, BC_MSG_MIT_CFG_DEFAULT, BC_MSG_MIT_CFG_DEFAULT }, \
    { BC_R(0.0), BC_R(1.5) }, { BC_R(0.0), BC_R(3.141592653589793) } }

typedef struct {
    real_t p_des;  /* desired position (rad) */
    real_t v_des;  /* desired velocity (rad/s) */
    real_t kp;     /* position gain (N m/rad) */
    real_t kd;     /* velocity gain (N m s/rad) */
    real_t t_ff;   /* feed-forward torque (N m) */
} bc_msg_cmd_t;

typedef struct {
    int motor;  /* motor id 1..3 */
    real_t p;   /* position (rad) */
    real_t v;   /* velocity (rad/s) */
    real_t t;   /* torque (N m) */
} bc_msg_reply_t;

typedef struct {
    real_t h_ref;          /* COM height reference (m) */
    real_t torso_ref;      /* torso absolute angle reference (rad) */
    uint8_t mode_request;  /* BC_MSG_REQ_* */
    uint16_t seq;          /* +1 per frame, wraps */
} bc_msg_ref_t;

typedef struct {
    uint8_t mode;        /* controller mode (bc_mode_t) */
    int8_t mpc_code;     /* seed break code of the last MPC solve */
    uint16_t mpc_iters;  /* iterations; the frame saturates at 255 */
    uint32_t faults;     /* fault mask; the frame carries bits 0..23 */
    uint16_t seq;        /* +1 per frame, wraps */
} bc_msg_status_t;

void bc_msg_cfg_default(bc_msg_cfg_t *cfg);
/* BC_ERR_CONFIG unless every range is finite with min < max. */
int bc_msg_cfg_check(const bc_msg_cfg_t *cfg);

/* Quantiser shared by every field: clamp x to [r->min, r->max], scale to
 * 0..2^bits-1 counts, round half to even, then limit to max_count. x must be finite. */
uint32_t bc_msg_quantise(const bc_msg_range_t *r, int bits, uint32_t max_count, real_t x);
real_t bc_msg_dequantise(const bc_msg_range_t *r, int bits, uint32_t count);

/* Controller side. Non-finite inputs give BC_ERR_NUMERIC and leave *out untouched;
 * finite out-of-range values are clamped (that is the protocol, not an error).
 * unpack_reply: BC_ERR_MSG_ID unless the ID is 0x011..0x013 or 0 (stock driver);
 * BC_ERR_MSG_RANGE unless byte 0 is 1..3 and, on 0x01m, equal to m.
 * Every unpacker checks before it writes: on error *out is unchanged.
 * The packers do not re-check cfg: call bc_msg_cfg_check once at init. */
int bc_msg_pack_cmd(const bc_msg_cfg_t *cfg, int motor, const bc_msg_cmd_t *cmd,
                    bc_can_frame_t *out);
int bc_msg_unpack_reply(const bc_msg_cfg_t *cfg, const bc_can_frame_t *in,
                        bc_msg_reply_t *reply);
int bc_msg_pack_special(int motor, bc_msg_special_t kind, bc_can_frame_t *out);
/* Kind of a frame on a command ID: a special kind, or BC_MSG_SPECIAL_NONE. */
bc_msg_special_t bc_msg_special_kind(const bc_can_frame_t *in);

/* Motor side (the emulated driver, tests). unpack_cmd gives BC_ERR_MSG_SPECIAL for a
 * special frame (use bc_msg_special_kind), BC_ERR_MSG_RANGE for the reserved p_des count
 * 0xFFFF, and reports the motor from the ID. */
int bc_msg_unpack_cmd(const bc_msg_cfg_t *cfg, const bc_can_frame_t *in, int *motor,
                      bc_msg_cmd_t *cmd);
int bc_msg_pack_reply(const bc_msg_cfg_t *cfg, const bc_msg_reply_t *reply,
                      bc_can_frame_t *out);

/* Reference and status frames. */
int bc_msg_pack_ref(const bc_msg_cfg_t *cfg, const bc_msg_ref_t *ref, bc_can_frame_t *out);
int bc_msg_unpack_ref(const bc_msg_cfg_t *cfg, const bc_can_frame_t *in, bc_msg_ref_t *ref);
int bc_msg_pack_status(const bc_msg_status_t *st, bc_can_frame_t *out);
int bc_msg_unpack_status(const bc_can_frame_t *in, bc_msg_status_t *st);
#endif
