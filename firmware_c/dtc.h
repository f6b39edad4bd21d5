/* DTC memory (mirror of firmware_py/core/dtc.py): UDS status bytes, the J1979 life cycle (pending, confirmed,
 * MIL, aging, permanent DTCs), freeze frames, mode 06 results and the persistent NVM image (same bytes).
 *
 * Fixed-size memory owned by the caller: N_DTC entries (valve P0507, pressure P0106, lost communication U0100,
 * valve low P0506) and N_MON mode 06 tests. The fields follow the reference's D_*, G_*, M_* order, one 32-bit
 * word each (times and sequence numbers uint32_t, the rest int32_t) but for the mode 06 tests' 16-bit raw values
 * and 8-bit flags. Time is the tick argument in ms (a
 * wrapping 32-bit clock, compared wrap-safe). Freeze-frame and mode 06 values are scaled doubles, as in the
 * reference's wrappers. Never fails: bad input is an event bit or a status.
 */
#ifndef IDM_DTC_H
#define IDM_DTC_H

#include <stdbool.h>
#include <stdint.h>

#define IDM_N_DTC 4
#define IDM_N_MON 7
#define IDM_N_DECIDING 4 /* the first IDM_N_DECIDING tests decide the entries, in entry order */
#define IDM_DTC_IMAGE_SIZE 214u
#define IDM_FF_NA ((int32_t)-32768) /* a freeze-frame estimate not available (the estimator not running) */

#define IDM_DTC_VALVE ((int32_t)0)
#define IDM_DTC_PRESSURE ((int32_t)1)
#define IDM_DTC_LOST_COMM ((int32_t)2)
#define IDM_DTC_VALVE_LOW ((int32_t)3)

/* status byte bits */
#define IDM_TF ((int32_t)0x01)
#define IDM_TFTOC ((int32_t)0x02)
#define IDM_PENDING ((int32_t)0x04)
#define IDM_CONFIRMED ((int32_t)0x08)
#define IDM_TNCSLC ((int32_t)0x10)
#define IDM_TFSLC ((int32_t)0x20)
#define IDM_TNCTOC ((int32_t)0x40)
#define IDM_WIR ((int32_t)0x80)

/* event bits */
#define IDM_EV_NONE 0x000u
#define IDM_EV_FAILED 0x001u
#define IDM_EV_PASSED 0x002u
#define IDM_EV_PENDING 0x004u
#define IDM_EV_CONFIRMED 0x008u
#define IDM_EV_MIL_ON 0x010u
#define IDM_EV_MIL_OFF 0x020u
#define IDM_EV_ERASED 0x040u
#define IDM_EV_PERMANENT_ERASED 0x080u
#define IDM_EV_BAD_INDEX 0x100u
#define IDM_EV_RESUMED 0x200u

/* set_monitor_result status bits */
#define IDM_MON_OK ((int32_t)0)
#define IDM_MON_UNKNOWN ((int32_t)1)
#define IDM_MON_SATURATED ((int32_t)2)
#define IDM_MON_REFUSED ((int32_t)4)
#define IDM_MON_HELD ((int32_t)8)

/* image status */
#define IDM_IMG_OK ((int32_t)0)
#define IDM_IMG_EMPTY ((int32_t)1)
#define IDM_IMG_BAD_SIZE ((int32_t)2)
#define IDM_IMG_BAD_MAGIC ((int32_t)3)
#define IDM_IMG_BAD_CRC ((int32_t)4)
#define IDM_IMG_FOREIGN ((int32_t)5)

#define IDM_NO_CYCLE_ID 0xFFFFFFFFu

typedef struct {        /* per-DTC state (D_* order) */
    int32_t status;     /* UDS status byte */
    int32_t deb;        /* debounce direction: 0 none, 1 failing, -1 passing */
    uint32_t deb_t0;    /* [ms] start of the current run of equal reports */
    int32_t fail_cyc;   /* consecutive failing cycles, saturating at 255 */
    int32_t pass_cyc;   /* consecutive passing cycles while WIR is on */
    int32_t warmups;    /* warm-up cycles without failure since WIR went off */
    int32_t perm;       /* permanent DTC flag */
    uint32_t ff_seq;    /* freeze-frame sequence number (0 = none) */
    int32_t ff_map;     /* 0.01 kPa */
    int32_t ff_rpm;     /* 0.25 rpm */
    int32_t ff_speed;   /* km/h */
    int32_t ff_coolant; /* degC */
    int32_t ff_iac;     /* 0.01 % */
    uint32_t ff_tick;   /* [ms] time of the snapshot */
    int32_t ff_fv;      /* fault estimator's valve bias, 0.01 % (signed; IDM_FF_NA = not available) */
    int32_t ff_fp;      /* fault estimator's MAP bias, 0.01 kPa (signed; IDM_FF_NA = not available) */
} idm_dtc_entry_t;

typedef struct {          /* global state (G_* order) */
    uint32_t gen;         /* generation: +1 per persistent change (wraps) */
    uint32_t ff_seq;      /* next freeze-frame sequence number */
    int32_t warmups_clr;  /* warm-up cycles since the last clear, saturating at 255 */
    int32_t in_cycle;     /* 1 inside an operation cycle */
    uint32_t cycles;      /* operation cycles ended (wraps) */
    uint32_t cycle_id;    /* id of the open cycle (IDM_NO_CYCLE_ID = none) */
    uint32_t clears;      /* clears since init (not persisted) */
} idm_dtc_global_t;

typedef struct {      /* one mode 06 test (M_* order): published result, then the candidate; raw values in 16 bits,
                       * flags in 8 */
    uint16_t value;   /* raw 16-bit */
    uint16_t min;
    uint16_t max;
    uint8_t valid;
    uint16_t c_value;
    uint16_t c_min;
    uint16_t c_max;
    uint8_t c_valid;
    uint8_t c_fail;   /* candidate verdict: 1 = outside its limits */
} idm_dtc_mon_t;

typedef struct {
    idm_dtc_entry_t d[IDM_N_DTC];
    idm_dtc_global_t g;
    idm_dtc_mon_t m[IDM_N_MON];
} idm_dtc_state_t;

/* The calibrations hold each value in the narrowest type its range in dtc.make_cal allows (the generator's
 * initializers are range-checked by the compiler: -Werror turns an overflowing constant into an error) */
typedef struct {         /* per-DTC calibration (C_* order) */
    uint16_t code;       /* J2012 two-byte DTC, 0 .. 0xFFFF */
    int32_t fail_ticks;  /* [ms] failing reports held this long before a qualified failure, 0 .. 3,600,000 */
    int32_t pass_ticks;  /* [ms] passing reports held this long before a qualified pass, 0 .. 3,600,000 */
    uint8_t confirm;     /* failing cycles to confirm, 1 .. 255 */
    uint8_t mil_off;     /* passing cycles to switch WIR off, 1 .. 255 */
    uint8_t erase;       /* warm-up cycles to erase, 1 .. 255 */
} idm_dtc_entry_cal_t;

typedef struct {         /* mode 06 test calibration (MC_* order) */
    uint8_t mid;         /* 0x01 .. 0xFF */
    uint8_t tid;         /* 0x01 .. 0xFF */
    uint8_t uasid;       /* 0x01 .. 0xFF */
    int32_t is_signed;   /* 0 / 1 (a word: it selects the clip range of every mode 06 candidate, and a byte load
                          * made GCC's -Os selection 4 to 6 instructions longer per report on the Cortex-M4F) */
    uint8_t entry;       /* the DTC entry the test decides, 0 .. IDM_N_DTC - 1 */
} idm_dtc_mon_cal_t;

typedef struct {
    idm_dtc_entry_cal_t c[IDM_N_DTC];
    idm_dtc_mon_cal_t mon[IDM_N_MON];
} idm_dtc_cal_t;

#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
typedef struct {                 /* the mode 06 tests' scalings: idm_dtc_set_monitor_result's (dtc_scaled.c, host
                                  * code), not the target's calibration (the monitor hands raw values) */
    double mon_scale[IDM_N_MON]; /* scaled units per raw bit */
} idm_dtc_scale_t;
#endif

typedef struct { /* the freeze-frame values of a report, in their fields' units (integers) */
    int32_t map;     /* 0.01 kPa, 0 .. 65535 */
    int32_t rpm;     /* 0.25 rpm, 0 .. 65535 */
    int32_t speed;   /* km/h, 0 .. 255 */
    int32_t iac;     /* 0.01 %, 0 .. 65535 */
    int32_t coolant; /* degC, -40 .. 215 */
    int32_t fv;      /* the estimator's valve bias, 0.01 %, -32767 .. 32767 (IDM_FF_NA: not available) */
    int32_t fp;      /* the estimator's MAP bias, 0.01 kPa, -32767 .. 32767 (IDM_FF_NA: not available) */
} idm_dtc_ff_t;

void idm_dtc_init(idm_dtc_state_t *st);
/* one raw test result with its freeze-frame values in their fields' units: integer arithmetic only (the monitor's
 * path); idm_dtc_report takes them scaled (double, NaN = not available) and quantises them first. ff is read only
 * for a failing result (a passing one takes no freeze frame) */
uint32_t idm_dtc_report_raw(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t idx, bool failed, uint32_t tick,
                            const idm_dtc_ff_t *ff);
#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
uint32_t idm_dtc_report(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t idx, bool failed, uint32_t tick,
                        double map_kpa, double rpm, double speed_kph, double iac_pct, double coolant_c, double fv_pct,
                        double fp_kpa);
#endif
void idm_dtc_cycle_start(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, uint32_t cycle_id,
                         uint32_t events[IDM_N_DTC]);
void idm_dtc_cycle_end(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, bool warm_up, uint32_t events[IDM_N_DTC]);
void idm_dtc_clear(idm_dtc_state_t *st);
#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
int32_t idm_dtc_set_monitor_result(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, const idm_dtc_scale_t *sc,
                                   int32_t mid, int32_t tid, double value, double vmin, double vmax);
#endif
/* the candidate of test row j from its raw value r (rounded; outside the 16-bit range it is clipped: SATURATED),
 * the verdict of the unrounded value (above the upper limit, below the lower) and the raw limits lo <= hi:
 * integer arithmetic only (the monitor's path; idm_dtc_set_monitor_result encodes scaled values first) */
int32_t idm_dtc_set_monitor_raw(idm_dtc_state_t *st, const idm_dtc_cal_t *cal, int32_t j, int32_t r, bool above,
                                bool below, int32_t lo, int32_t hi);
uint32_t idm_crc32(const uint8_t *data, uint32_t n, uint32_t crc);
void idm_dtc_to_image(const idm_dtc_state_t *st, const idm_dtc_cal_t *cal, uint8_t out[IDM_DTC_IMAGE_SIZE]);
int32_t idm_dtc_check_image(const uint8_t *data, uint32_t len, const idm_dtc_cal_t *cal);
int32_t idm_dtc_from_image(idm_dtc_state_t *st, const uint8_t *data, uint32_t len, const idm_dtc_cal_t *cal);

#endif
