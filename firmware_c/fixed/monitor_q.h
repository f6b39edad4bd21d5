/* The fixed-point monitor step (C build of firmware_py/core/fixed/monitor_q.py): one received frame through the
 * frame codec, supervision, both fixed-point detectors (from the raw CAN values), the DTC sources and the DTC memory
 * with its mode 06 table; the watchdog tick; the poll of a clear. Integer only (no float type: the shared blocks'
 * headers are compiled with IDM_INTEGER_ONLY, which leaves out their scaled double parts), bit for bit the Python
 * model. The caller owns the state (one idq_mon_t) and the calibration (idq_mon_cal_t); nothing here allocates,
 * blocks or calls a library. The fault estimator is a build option (IDQ_WITH_ESTIMATOR, below); without it its
 * mode 06 tests stay "not completed" and the freeze frames' estimates "not available". */
#ifndef IDQ_MONITOR_Q_H
#define IDQ_MONITOR_Q_H

#include <stdbool.h>
#include <stdint.h>

#include "dtc.h"
#include "frames.h"
#include "layouts.h"
#include "qlayout.h"

/* IDQ_WITH_ESTIMATOR 1: the fixed-point fault estimator (estimator_q.c) is part of the build (the host library); 0
 * (the default, the Cortex-M3 image): it is not compiled, the monitor state has no place for it, and the host refuses
 * a calibration that switches it on. With it, the caller attaches its state (idq_mon_attach_estimator) and gives
 * its calibration (cal->eqc, cal->emon); it runs while cal->mon->estimator is 1 and one is attached. */
#ifndef IDQ_WITH_ESTIMATOR
#define IDQ_WITH_ESTIMATOR 0
#endif
#if IDQ_WITH_ESTIMATOR
#include "estimator_q.h"
#endif

/* event bits of one call (monitor.EV_*) */
#define IDQ_MON_EV_DTC ((uint32_t)1u)
#define IDQ_MON_EV_RESYNC ((uint32_t)2u)
#define IDQ_MON_EV_TIMEOUT ((uint32_t)4u)
#define IDQ_MON_EV_CYCLE_END ((uint32_t)8u)
#define IDQ_MON_EV_CYCLE_START ((uint32_t)16u)
#define IDQ_MON_EV_ALARM ((uint32_t)32u)
#define IDQ_MON_EV_LEARNED ((uint32_t)64u)

/* frame kinds (monitor.K_*) */
#define IDQ_MON_K_NONE 0
#define IDQ_MON_K_SENSOR 1
#define IDQ_MON_K_STATUS 2
#define IDQ_MON_K_UNKNOWN 3

/* DTC sources (monitor.SRC_*; "estimator" is refused by the calibration builder) */
#define IDQ_MON_SRC_MODEL 0
#define IDQ_MON_SRC_LDA 1
#define IDQ_MON_SRC_EITHER 2
#define IDQ_MON_SRC_BOTH 3
#define IDQ_MON_SRC_EST 4 /* the fault estimator (IDQ_WITH_ESTIMATOR builds) */

/* decision bits (monitor.DEC_*) */
#define IDQ_MON_DEC_MODEL_VALVE 1
#define IDQ_MON_DEC_MODEL_PRESSURE 2
#define IDQ_MON_DEC_LDA_VALVE 4
#define IDQ_MON_DEC_LDA_PRESSURE 8
#define IDQ_MON_DEC_MODEL_VALVE_LOW 16
#define IDQ_MON_DEC_EST_VALVE 32
#define IDQ_MON_DEC_EST_PRESSURE 64
#define IDQ_MON_DEC_EST_VALVE_LOW 128

typedef struct { /* the monitor's own integer state (monitor.MON_I, entry order) */
    int32_t cycle_open;
    int32_t op_cycle;
    int32_t frozen;
    int32_t alarms;
    int32_t n_status;
    int32_t n_status_bad;
    int32_t n_unknown;
    int32_t gap_ms;
    int32_t have_sensor;
    uint32_t last_sensor_ms;
    int32_t have_status;
    uint32_t last_status_ms;
    uint32_t last_now_ms;
    int32_t have_report;
    uint32_t last_report_ms;
    int32_t last_valve;
    int32_t last_press;
    int32_t last_valve_low;
    int32_t lost_failing;
    uint32_t clears_seen;
    int32_t learned_gen;
    int32_t mode06_saturated;
    int32_t mode06_refused;
    int32_t engine_running;
    int32_t map_raw;
    int32_t rpm_raw;
    int32_t iac_raw;
    int32_t coolant_raw;
    int32_t coolant_min_raw;
    int32_t coolant_max_raw;
    int32_t report_pending; /* periodic reports still to make, one bit per DTC entry (1 << IDM_DTC_VALVE ...) */
} idq_mon_i_t;

typedef struct { /* what the last call did (monitor.OUT; the accepted sample's raw values, when tick >= 0, are
                  * the monitor's mi.map_raw, rpm_raw and iac_raw: not copied here) */
    int32_t tick;
    int8_t kind;
    int8_t verdict;
    uint8_t model_bits;
    uint8_t lda_bits;
    uint8_t dec_bits;
    uint8_t valve;
    uint8_t pressure;
    uint8_t valve_low;
    uint8_t valve_suspended;
    uint8_t events;
    uint8_t est_bits; /* the fault estimator's bits (0 while it does not run) */
    uint8_t pad;
} idq_mon_out_t;

typedef struct { /* the whole monitor state: the caller's, one per monitor */
    idq_mon_i_t mi;
    idm_sup_state_t sup;
    int32_t ic[IDQ_IC_N];       /* the data-driven detector's input check */
    int32_t m_q[IDQ_MS_N];      /* model-based detector, Q state (qspec.QSTATE) */
    int32_t m_ist[IDQ_MI_N];    /* ... its integer state */
    int32_t l_q[IDQ_LS_N];      /* data-driven detector, Q state (qspec.QLSTATE) */
    int32_t l_si[IDQ_LI_N];     /* ... its integer state */
    idm_dtc_state_t dtc;
    int32_t learned[IDQ_M_NL];  /* model-based learned values kept across cycles (Q) */
    int32_t lda_learned[IDQ_L_NL]; /* data-driven learned reference (Q) */
    idq_mon_out_t out;
#if IDQ_WITH_ESTIMATOR
    struct idq_mon_est *est; /* the fault estimator's state, the caller's (idq_mon_attach_estimator); NULL = none */
#endif
} idq_mon_t;

#if IDQ_WITH_ESTIMATOR
typedef struct idq_mon_est { /* the fault estimator's state (monitor_q.SE) */
    int32_t q[IDQ_ES_N];           /* its Q state (qspec.QESTATE) */
    int32_t ist[IDQ_EI_N];         /* its integer state (qspec.QEISTATE) */
    int32_t learned[IDQ_E_NL];     /* its learned values kept across cycles (Q) */
} idq_mon_est_t;

typedef struct { /* its mode 06 and freeze-frame gains (monitor_q.MON_QE, entry order) */
    int32_t ge[4];                 /* its valve, pressure, lower pressure, lower valve CUSUMs */
    int32_t sh;                    /* their one shift */
    int32_t q_valve;               /* the valve bias estimate (U) to the valve_est test's raw unit */
    int32_t q_valve_low;           /* ... to the valve_low_est test's */
    int32_t q_pressure;            /* the MAP bias estimate (P) to the pressure_est test's */
    int32_t shq;                   /* their one shift (>= 32) */
    int32_t ff_valve;              /* freeze frame: U to 0.01 % */
    int32_t ff_pressure;           /* P to 0.01 kPa */
    int32_t shf;                   /* their one shift */
} idq_mon_ecal_t;
#endif

typedef struct { /* the monitor's own integer calibration: monitor.MON_CI, then monitor_q.MON_Q (entry order) */
    int32_t sensor_id;
    int32_t status_id;
    int32_t src_valve;
    int32_t src_pressure;
    int32_t keep_learned;
    int32_t report_ms;
    int32_t stale_ms;
    int32_t estimator;             /* 1: the fault estimator runs (IDQ_WITH_ESTIMATOR builds, one attached) */
    int32_t mid_tid[IDM_N_MON][2];
    int32_t warmup_rise_raw;
    int32_t warmup_min_raw;
    int32_t lim[IDM_N_MON][2];     /* mode 06 limits (min, max) of each test, raw */
    int32_t row[IDM_N_MON];        /* that test's row in the DTC memory's mode 06 table */
    int32_t gm[4];                 /* mode 06 gains of the valve, pressure, lower pressure, lower valve CUSUMs */
    int32_t sh;                    /* their one shift: raw = (S gm + 2^(sh - 1)) >> sh */
    int32_t q_lda_valve;           /* the data-driven latched alarm (2.00) in the valve test's raw unit */
    int32_t q_lda_pressure;
} idq_mon_ical_t;

typedef struct { /* the calibration: the monitor's own values and the blocks' constant calibrations */
    const idm_frames_cal_t *frames;
    const idm_sup_cal_t *sup;
    const idm_dtc_cal_t *dtc;
    const int32_t *mqc; /* [IDQ_MC_N] model_fdi_q.make_cal */
    const int32_t *lqc; /* [IDQ_LC_N] lda_q.make_cal */
    const idq_mon_ical_t *mon;
#if IDQ_WITH_ESTIMATOR
    const int32_t *eqc;            /* [IDQ_EC_N] estimator_q.make_cal */
    const idq_mon_ecal_t *emon;
#endif
} idq_mon_cal_t;

/* A fresh monitor (the DTC memory fresh: load an NVM image into m->dtc and learned values after this). */
void idq_mon_init(idq_mon_t *m, const idq_mon_cal_t *cal);
#if IDQ_WITH_ESTIMATOR
/* Attach the fault estimator's state (the caller's; after idq_mon_init, before the first step) and reset it (no
 * learned values: load them into est->learned after this). */
void idq_mon_attach_estimator(idq_mon_t *m, idq_mon_est_t *est);
#endif
/* One received frame: 11-bit ID, received length, bytes (read only when dlc is 8), the 32-bit ms clock.
 * Returns the IDQ_MON_EV_* bits (also in m->out.events). */
uint32_t idq_mon_step(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t frame_id, uint32_t dlc, const uint8_t *data,
                      uint32_t now_ms);
/* Notice silence (periodically): U0100 fails and the detectors freeze once the stream is silent. */
uint32_t idq_mon_tick(idq_mon_t *m, const idq_mon_cal_t *cal, uint32_t now_ms);
/* After an OBD request: notice a clear it made (the learned values go). */
uint32_t idq_mon_poll_clear(idq_mon_t *m, const idq_mon_cal_t *cal);
/* An OBD handler outside this build (the host's) cleared a copy of the memory, whose NVM image is img: the memory
 * becomes that image and its clear count moves as a clear here would move it (the next poll acts on it). */
void idq_mon_load_cleared(idq_mon_t *m, const idq_mon_cal_t *cal, const uint8_t *img, uint32_t len);
/* The integer live values (live.LIVE_I) as of the last call, computed on request. The float live values of an OBD
 * handler are the raw values m->mi.map_raw, rpm_raw, iac_raw, coolant_raw times their DBC factors; *sensors_stale
 * and *status_stale say when they are "not available". */
void idq_mon_live(const idq_mon_t *m, const idq_mon_cal_t *cal, idm_live_i_t *li, bool *sensors_stale,
                  bool *status_stale);

#endif
