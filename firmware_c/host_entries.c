/* The blocks' entry points that no monitor path reaches (no call from idm_mon_step, idm_mon_tick, idm_mon_live,
 * the OBD handlers or the NVM images): the mirrors of the Python blocks' functions that the host, the simulator's
 * side and the tests call. The frame encoder and the generic CRC over n bytes (the sender's side: the monitor
 * decodes, and checks the CRC with idm_e2e_crc), the alive-counter classification as a function (supervision does
 * its own), supervision's telemetry, the learned image's capture count and the monitor's last sample (host
 * queries; the target vector runner links it too). Host code: the core's target objects do not hold it
 * (docs/porting.md, "Budgets"). */
#include <math.h>
#include <string.h>

#include "csem.h"
#include "frames.h"
#include "learned_image.h"
#include "monitor.h"
#include "supervision.h"

uint8_t idm_crc8_j1850(const idm_frames_cal_t *cal, const uint8_t *data, uint32_t n, uint8_t start)
{
    uint8_t crc = start;
    uint32_t i;
    for (i = 0u; i < n; i++) {
        crc = cal->crc_table[(uint8_t)(crc ^ data[i])];
    }
    return (uint8_t)(crc ^ cal->crc_xorout);
}

int32_t idm_counter_check(const idm_frames_cal_t *cal, int32_t prev, int32_t counter, int32_t *lost)
{
    int32_t status;
    *lost = 0;
    if (prev < 0) {
        status = IDM_CNT_INITIAL;
    } else {
        int32_t delta = idm_mod_nonneg(counter - prev, cal->counter_modulo);
        if (delta == 1) {
            status = IDM_CNT_OK;
        } else if (delta == 0) {
            status = IDM_CNT_REPEATED;
        } else if (delta <= cal->max_delta_counter) {
            status = IDM_CNT_LOST;
            *lost = delta - 1;
        } else {
            status = IDM_CNT_WRONG_SEQUENCE;
            *lost = delta - 1;
        }
    }
    return status;
}

static void put_u16le(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8u) & 0xFFu);
}

void idm_pack_sensors_raw(const idm_frames_cal_t *cal, int32_t counter, int32_t range_flags, int32_t map_raw,
                          int32_t speed_raw, int32_t iac_raw, uint8_t out[8])
{
    uint32_t b1 = ((uint32_t)counter & 0xFu) | (((uint32_t)range_flags & 0x7u) << 4u);
    out[0] = 0u;
    out[1] = (uint8_t)b1;
    put_u16le(&out[2], (uint32_t)map_raw);
    put_u16le(&out[4], (uint32_t)speed_raw); /* two's complement low 16 bits */
    put_u16le(&out[6], (uint32_t)iac_raw);
    out[0] = idm_e2e_crc(cal, cal->sensor_id, out);
}

void idm_sup_telemetry(const idm_sup_state_t *st, int32_t out[IDM_SUP_N_TELEMETRY])
{
    /* the Python reference adds the four reject counters in int64; each is at most INT32_MAX, so the sum is
     * formed in int64 and saturated here (a difference only after 2**31 rejected frames) */
    int64_t rej = (int64_t)st->n_dlc + (int64_t)st->n_crc + (int64_t)st->n_repeated + (int64_t)st->n_range;
    out[0] = st->n_rx;
    out[1] = st->n_used;
    out[2] = (rej > (int64_t)IDM_I32_MAX) ? IDM_I32_MAX : (int32_t)rej;
    out[3] = st->n_lost;
    out[4] = st->n_late;
    out[5] = st->n_timeouts;
    out[6] = st->n_resync;
}

uint32_t idm_learned_captures(const uint8_t *data, uint32_t len)
{
    uint32_t n = 0u;
    if (((len == IDM_LEARNED_IMAGE_SIZE) || (len == IDM_LEARNED_IMAGE_V2_SIZE)) && (memcmp(data, idm_learned_magic, 4u) == 0)) {
        n = ((uint32_t)data[12] << 24u) | ((uint32_t)data[13] << 16u) | ((uint32_t)data[14] << 8u) | (uint32_t)data[15];
    }
    return n;
}

void idm_mon_sample(const idm_mon_t *m, int32_t *tick, float *y1, float *y2, float *theta)
{
    bool used = (m->out.kind == (int8_t)IDM_MON_K_SENSOR) && (m->out.verdict >= 0) &&
                (m->out.verdict < (int8_t)IDM_V_REJ_DLC);
    if (used) { /* the values mon_sensor handed the detectors */
        *tick = m->sup.tick;
        *y1 = (float)m->mi.map_raw / IDM_MON_MAP_UNITS;
        *y2 = (float)m->mi.rpm_raw / IDM_MON_SPEED_UNITS;
        *theta = (float)m->mi.iac_raw / IDM_MON_IAC_UNITS;
    } else {
        *tick = -1;
        *y1 = ((float)NAN);
        *y2 = ((float)NAN);
        *theta = ((float)NAN);
    }
}
