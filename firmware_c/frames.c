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

uint8_t idm_e2e_crc(const idm_frames_cal_t *cal, uint32_t frame_id, const uint8_t data[8])
{
    uint8_t crc = cal->crc_table[(uint8_t)(cal->crc_init ^ (uint8_t)(frame_id & 0xFFu))];
    uint32_t i;
    crc = cal->crc_table[(uint8_t)(crc ^ (uint8_t)((frame_id >> 8u) & 0xFFu))];
    for (i = 1u; i < 8u; i++) {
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

bool idm_to_raw(double value, const idm_scaling_t *sc, int32_t *raw)
{
    bool sat = true;
    if (value != value) {
        *raw = sc->raw_min;
    } else {
        double x = (value / sc->factor) + 0.5;
        if (x >= ((double)sc->raw_max + 1.0)) {
            *raw = sc->raw_max;
        } else if (x < (double)sc->raw_min) {
            *raw = sc->raw_min;
        } else {
            *raw = (int32_t)idm_floor_d(x); /* raw_min <= x < raw_max + 1 */
            sat = false;
        }
    }
    return sat;
}

static void put_u16le(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8u) & 0xFFu);
}

static uint32_t get_u16le(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8u);
}

static int32_t get_s16le(const uint8_t *p)
{
    uint32_t v = get_u16le(p);
    int32_t r;
    if (v >= 0x8000u) {
        r = (int32_t)v - 65536;
    } else {
        r = (int32_t)v;
    }
    return r;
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

int32_t idm_pack_sensors(const idm_frames_cal_t *cal, int32_t counter, double map_kpa, double speed_rpm,
                         double iac_pct, uint8_t out[8])
{
    int32_t m;
    int32_t s;
    int32_t i;
    int32_t flags = 0;
    if (idm_to_raw(map_kpa, &cal->map, &m)) {
        flags |= (int32_t)IDM_SENS_MAP_RANGE;
    }
    if (idm_to_raw(speed_rpm, &cal->speed, &s)) {
        flags |= (int32_t)IDM_SENS_SPEED_RANGE;
    }
    if (idm_to_raw(iac_pct, &cal->iac, &i)) {
        flags |= (int32_t)IDM_SENS_IAC_RANGE;
    }
    idm_pack_sensors_raw(cal, counter, flags, m, s, i, out);
    return flags;
}

void idm_unpack_sensors(const idm_frames_cal_t *cal, const uint8_t *data, uint32_t len, idm_sensors_t *out)
{
    if (len != (uint32_t)cal->dlc) {
        out->status = IDM_E2E_WRONG_DLC;
        out->counter = 0;
        out->range_flags = 0;
        out->map_kpa = 0.0;
        out->speed_rpm = 0.0;
        out->iac_pct = 0.0;
    } else {
        uint32_t counter = (uint32_t)data[1] & 0xFu;
        uint32_t flags = ((uint32_t)data[1] >> 4u) & 0x7u;
        out->status = IDM_E2E_WRONG_CRC;
        if (data[0] == idm_e2e_crc(cal, cal->sensor_id, data)) {
            out->status = IDM_E2E_OK;
        }
        out->counter = (int32_t)counter;
        out->range_flags = (int32_t)flags;
        out->map_kpa = (double)get_u16le(&data[2]) * cal->map.factor;
        out->speed_rpm = (double)get_s16le(&data[4]) * cal->speed.factor;
        out->iac_pct = (double)get_u16le(&data[6]) * cal->iac.factor;
    }
}

bool idm_pack_status(const idm_frames_cal_t *cal, int32_t counter, bool ignition_on, bool engine_running,
                     bool engine_stalled, int32_t operation_cycle, double coolant_c, double time_since_start_s,
                     uint8_t out[8])
{
    int32_t c;
    int32_t t;
    bool fc = idm_to_raw(coolant_c, &cal->coolant, &c);
    bool ft = idm_to_raw(time_since_start_s, &cal->time_since_start, &t);
    bool flag = fc || ft;
    uint32_t b1 = (uint32_t)counter & 0xFu;
    if (ignition_on) {
        b1 |= 0x10u;
    }
    if (engine_running) {
        b1 |= 0x20u;
    }
    if (engine_stalled) {
        b1 |= 0x40u;
    }
    if (flag) {
        b1 |= 0x80u;
    }
    out[0] = 0u;
    out[1] = (uint8_t)b1;
    put_u16le(&out[2], (uint32_t)operation_cycle & 0xFFFFu);
    put_u16le(&out[4], (uint32_t)c);
    put_u16le(&out[6], (uint32_t)t);
    out[0] = idm_e2e_crc(cal, cal->status_id, out);
    return flag;
}

void idm_unpack_status(const idm_frames_cal_t *cal, const uint8_t *data, uint32_t len, idm_status_t *out)
{
    if (len != (uint32_t)cal->dlc) {
        out->status = IDM_E2E_WRONG_DLC;
        out->counter = 0;
        out->ignition_on = false;
        out->engine_running = false;
        out->engine_stalled = false;
        out->range_flag = false;
        out->operation_cycle = 0;
        out->coolant_c = 0.0;
        out->time_since_start_s = 0.0;
    } else {
        uint32_t b1 = data[1];
        uint32_t counter = b1 & 0xFu;
        out->status = IDM_E2E_WRONG_CRC;
        if (data[0] == idm_e2e_crc(cal, cal->status_id, data)) {
            out->status = IDM_E2E_OK;
        }
        out->counter = (int32_t)counter;
        out->ignition_on = (b1 & 0x10u) != 0u;
        out->engine_running = (b1 & 0x20u) != 0u;
        out->engine_stalled = (b1 & 0x40u) != 0u;
        out->range_flag = (b1 & 0x80u) != 0u;
        out->operation_cycle = (int32_t)get_u16le(&data[2]);
        out->coolant_c = (double)get_s16le(&data[4]) * cal->coolant.factor;
        out->time_since_start_s = (double)get_u16le(&data[6]) * cal->time_since_start.factor;
    }
}
