/* The DTC memory's scaled conveniences (dtc.h): a report with scaled freeze-frame values and a mode 06 result
 * from a scaled value and scaled limits, in double, converted and handed to the integer entry points
 * (idm_dtc_report_raw, idm_dtc_set_monitor_raw). For the host's tools and the tests; the monitor hands the raw
 * values itself (monitor.c), so these are not part of the target's core (Makefile: SCALED_SRC). */
#include "dtc.h"

#include "csem.h"

static int32_t ds_low16(int32_t x)
{
    uint32_t u = (uint32_t)x & 0xFFFFu;
    return (int32_t)u;
}

static int32_t ds_sat_i32(int32_t x, int32_t lo, int32_t hi)
{
    int32_t r = x;
    if (x < lo) {
        r = lo;
    } else if (x > hi) {
        r = hi;
    } else {
        /* inside */
    }
    return r;
}

/* floor(x + 0.5) saturated to [lo, hi], comparisons first (so +/-inf saturates); NaN -> nan_value */
static int32_t ds_quant(double x, int32_t lo, int32_t hi, int32_t nan_value)
{
    int32_t r;
    if (x != x) {
        r = nan_value;
    } else if (x >= (double)hi) {
        r = hi;
    } else if (x <= (double)lo) {
        r = lo;
    } else {
        r = ds_sat_i32((int32_t)idm_round_half_up_d(x), lo, hi); /* lo < x < hi */
    }
    return r;
}

uint32_t idm_dtc_report(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t idx, bool failed, uint32_t tick,
                        double map_kpa, double rpm, double speed_kph, double iac_pct, double coolant_c, double fv_pct,
                        double fp_kpa)
{
    idm_dtc_ff_t ff;
    ff.map = ds_quant(map_kpa * 100.0, 0, 65535, 0);
    ff.rpm = ds_quant(rpm * 4.0, 0, 65535, 0);
    ff.speed = ds_quant(speed_kph, 0, 255, 0);
    ff.iac = ds_quant(iac_pct * 100.0, 0, 65535, 0);
    ff.coolant = ds_quant(coolant_c, -40, 215, -40);
    ff.fv = ds_quant(fv_pct * 100.0, -32767, 32767, IDM_FF_NA);
    ff.fp = ds_quant(fp_kpa * 100.0, -32767, 32767, IDM_FF_NA);
    return idm_dtc_report_raw(st, cal, idx, failed, tick, &ff);
}

/* scaled value -> saturated 16-bit raw (two's complement for signed IDs); *clipped = 1 if clipped */
static int32_t ds_encode(double x, double scale, bool sg, int32_t *clipped)
{
    int32_t raw = 0;
    *clipped = 1;
    if (x == x) {
        double q = x / scale;
        double aq = (q < 0.0) ? -q : q;
        int64_t r;
        int32_t lo = 0;
        int32_t hi = 65535;
        if (sg) {
            lo = -32768;
            hi = 32767;
        }
        if (aq < 1e12) {
            r = idm_round_half_up_d(q);
        } else {
            r = (x > 0.0) ? INT64_C(1099511627776) : INT64_C(-1099511627776); /* +/-2**40 */
        }
        if ((r < (int64_t)lo) || (r > (int64_t)hi)) {
            *clipped = 1;
            raw = (r < (int64_t)lo) ? lo : hi;
        } else {
            *clipped = 0;
            raw = (int32_t)r;
        }
        raw = ds_low16(raw);
    }
    return raw;
}

static int32_t ds_signed16(int32_t r, bool sg)
{
    int32_t v = r;
    if (sg && (r >= 32768)) {
        v = r - 65536;
    }
    return v;
}

static int32_t ds_mon_index(const idm_dtc_cal_t *cal, int32_t mid, int32_t tid)
{
    int32_t r = -1;
    int32_t j;
    for (j = 0; (j < IDM_N_MON) && (r < 0); j++) {
        if (((int32_t)cal->mon[j].mid == mid) && ((int32_t)cal->mon[j].tid == tid)) {
            r = j;
        }
    }
    return r;
}

int32_t idm_dtc_set_monitor_result(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, const idm_dtc_scale_t *sc,
                                   int32_t mid, int32_t tid, double value, double vmin, double vmax)
{
    int32_t status = IDM_MON_UNKNOWN;
    int32_t j = ds_mon_index(cal, mid, tid);
    if (j >= 0) {
        bool sg = cal->mon[j].is_signed != 0;
        int32_t ca;
        int32_t cb;
        int32_t ce;
        int32_t a = ds_encode(value, sc->mon_scale[j], sg, &ca);
        int32_t b = ds_encode(vmin, sc->mon_scale[j], sg, &cb);
        int32_t e = ds_encode(vmax, sc->mon_scale[j], sg, &ce);
        int32_t lo = ds_signed16(b, sg);
        int32_t hi = ds_signed16(e, sg);
        status = IDM_MON_REFUSED;
        if (((cb | ce) == 0) && (lo <= hi) && (value == value)) {
            int32_t v = ds_signed16(a, sg);
            if ((ca != 0) && (v > 0)) { /* the clipped side, far enough out to stay clipped */
                v += 0x100000;
            } else if (ca != 0) {
                v -= 0x100000;
            } else {
                /* not clipped */
            }
            status = idm_dtc_set_monitor_raw(st, cal, j, v, (value > vmax), (value < vmin), lo, hi);
        }
    }
    return status;
}

