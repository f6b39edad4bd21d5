/* The frame codec's scaled conveniences (frames.h): physical values to and from the frames' raw fields, in
 * double. For the host's tools, the simulator side and the tests; the monitor itself works on the raw fields
 * (monitor.c), so these are not part of the target's core (Makefile: SCALED_SRC). */
#include "frames.h"

#include "csem.h"

static void fs_put_u16le(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8u) & 0xFFu);
}

static uint32_t fs_get_u16le(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8u);
}

static int32_t fs_get_s16le(const uint8_t *p)
{
    uint32_t v = fs_get_u16le(p);
    int32_t r;
    if (v >= 0x8000u) {
        r = (int32_t)v - 65536;
    } else {
        r = (int32_t)v;
    }
    return r;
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

int32_t idm_pack_sensors(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, int32_t counter, double map_kpa,
                         double speed_rpm, double iac_pct, uint8_t out[8])
{
    int32_t m;
    int32_t s;
    int32_t i;
    int32_t flags = 0;
    if (idm_to_raw(map_kpa, &sc->map, &m)) {
        flags |= (int32_t)IDM_SENS_MAP_RANGE;
    }
    if (idm_to_raw(speed_rpm, &sc->speed, &s)) {
        flags |= (int32_t)IDM_SENS_SPEED_RANGE;
    }
    if (idm_to_raw(iac_pct, &sc->iac, &i)) {
        flags |= (int32_t)IDM_SENS_IAC_RANGE;
    }
    idm_pack_sensors_raw(cal, counter, flags, m, s, i, out);
    return flags;
}

void idm_unpack_sensors(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, const uint8_t *data, uint32_t len,
                        idm_sensors_t *out)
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
        out->map_kpa = (double)fs_get_u16le(&data[2]) * sc->map.factor;
        out->speed_rpm = (double)fs_get_s16le(&data[4]) * sc->speed.factor;
        out->iac_pct = (double)fs_get_u16le(&data[6]) * sc->iac.factor;
    }
}

bool idm_pack_status(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, int32_t counter, bool ignition_on,
                     bool engine_running, bool engine_stalled, int32_t operation_cycle, double coolant_c,
                     double time_since_start_s, uint8_t out[8])
{
    int32_t c;
    int32_t t;
    bool fc = idm_to_raw(coolant_c, &sc->coolant, &c);
    bool ft = idm_to_raw(time_since_start_s, &sc->time_since_start, &t);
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
    fs_put_u16le(&out[2], (uint32_t)operation_cycle & 0xFFFFu);
    fs_put_u16le(&out[4], (uint32_t)c);
    fs_put_u16le(&out[6], (uint32_t)t);
    out[0] = idm_e2e_crc(cal, cal->status_id, out);
    return flag;
}

void idm_unpack_status(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, const uint8_t *data, uint32_t len,
                       idm_status_t *out)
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
        out->operation_cycle = (int32_t)fs_get_u16le(&data[2]);
        out->coolant_c = (double)fs_get_s16le(&data[4]) * sc->coolant.factor;
        out->time_since_start_s = (double)fs_get_u16le(&data[6]) * sc->time_since_start.factor;
    }
}
