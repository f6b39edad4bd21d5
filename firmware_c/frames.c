/* Frame codec (see frames.h). */
#include "frames.h"

#include "csem.h"

uint8_t idm_crc8_j1850(const idm_frames_cal_t *cal, const uint8_t *data, uint32_t n, uint8_t start)
{
    uint8_t crc = start;
    uint32_t i;
    for (i = 0u; i < n; i++) {
        crc = cal->crc_table[(uint8_t)(crc ^ data[i])];
    }
    return (uint8_t)(crc ^ cal->crc_xorout);
}

/* the CRC over the ID's two bytes and data[1..7], unrolled: the monitor's every frame (no loop counter) */
uint8_t idm_e2e_crc(const idm_frames_cal_t *cal, uint32_t frame_id, const uint8_t data[8])
{
    const uint8_t *t = cal->crc_table;
    uint8_t crc = t[(uint8_t)(cal->crc_init ^ (uint8_t)(frame_id & 0xFFu))];
    crc = t[(uint8_t)(crc ^ (uint8_t)((frame_id >> 8u) & 0xFFu))];
    crc = t[(uint8_t)(crc ^ data[1])];
    crc = t[(uint8_t)(crc ^ data[2])];
    crc = t[(uint8_t)(crc ^ data[3])];
    crc = t[(uint8_t)(crc ^ data[4])];
    crc = t[(uint8_t)(crc ^ data[5])];
    crc = t[(uint8_t)(crc ^ data[6])];
    crc = t[(uint8_t)(crc ^ data[7])];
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
