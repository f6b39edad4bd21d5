/* The monitor step (firmware_py/core/monitor.py): one received frame through supervision, both detectors and the
 * DTC memory; the watchdog tick; the poll of a clear made by the OBD handler. The caller owns the state (one
 * idm_mon_t) and the calibration (idm_mon_cal_t, pointing at the blocks' constant calibrations); nothing here
 * allocates, blocks or calls a library. Float32 detectors; the monitor's own quantities (the last received values,
 * freeze frames, mode 06 limits, the warm-up rule) are integers in the frames' raw units: no double anywhere. */
#ifndef IDM_MONITOR_H
#define IDM_MONITOR_H

#include <stdbool.h>
#include <stdint.h>

#include "dtc.h"
#include "frames.h"
#include "layouts.h"
#include "lda_detector.h"
#include "model_fdi.h"

/* IDM_WITH_ESTIMATOR 1: the fault estimator is part of the build (the host library: `--core c`, the estimator's
 * vectors); 0 (the default, the target image): it is not compiled or linked, nor its calibration, and the monitor
 * state has no place for it. A calibration that switches it on or names it a DTC source is then refused at
 * idm_mon_init (IDM_MON_INIT_NO_ESTIMATOR) and the monitor runs without it. */
#if IDM_WITH_ESTIMATOR /* (its default, 0, in layouts.h) */
#include "fault_estimator.h"
#endif

/* raw units per physical unit of the decoded signals (the DBC's factors 0.01 kPa, 0.25 rpm, 0.001 %): the
 * detectors' samples are raw / units in float (monitor.c) */
#define IDM_MON_MAP_UNITS 100.0f
#define IDM_MON_SPEED_UNITS 4.0f
#define IDM_MON_IAC_UNITS 1000.0f

/* idm_mon_init's status bits */
#define IDM_MON_INIT_OK ((int32_t)0)
#define IDM_MON_INIT_NO_ESTIMATOR ((int32_t)1) /* the calibration wants the fault estimator; this build has none */

/* event bits of one call (monitor.EV_*) */
#define IDM_MON_EV_DTC ((uint32_t)1u)
#define IDM_MON_EV_RESYNC ((uint32_t)2u)
#define IDM_MON_EV_TIMEOUT ((uint32_t)4u)
#define IDM_MON_EV_CYCLE_END ((uint32_t)8u)
#define IDM_MON_EV_CYCLE_START ((uint32_t)16u)
#define IDM_MON_EV_ALARM ((uint32_t)32u)
#define IDM_MON_EV_LEARNED ((uint32_t)64u)

/* frame kinds (monitor.K_*) */
#define IDM_MON_K_NONE 0
#define IDM_MON_K_SENSOR 1
#define IDM_MON_K_STATUS 2
#define IDM_MON_K_UNKNOWN 3

/* DTC sources (monitor.SRC_*) */
#define IDM_MON_SRC_MODEL 0
#define IDM_MON_SRC_LDA 1
#define IDM_MON_SRC_EITHER 2
#define IDM_MON_SRC_BOTH 3
#define IDM_MON_SRC_EST 4 /* the fault estimator alone (it must be enabled and attached) */

/* decision bits (monitor.DEC_*) */
#define IDM_MON_DEC_MODEL_VALVE 1
#define IDM_MON_DEC_MODEL_PRESSURE 2
#define IDM_MON_DEC_LDA_VALVE 4
#define IDM_MON_DEC_LDA_PRESSURE 8
#define IDM_MON_DEC_MODEL_VALVE_LOW 16
#define IDM_MON_DEC_EST_VALVE 32
#define IDM_MON_DEC_EST_PRESSURE 64
#define IDM_MON_DEC_EST_VALVE_LOW 128

typedef struct { /* the monitor's own integer state (monitor.MON_I's entries, grouped by width: each field as wide
                 * as its declared range needs; the flags and the report bits in 8 bits, the raw values in 16) */
    uint32_t last_sensor_ms;
    uint32_t last_status_ms;
    uint32_t last_now_ms;
    uint32_t last_report_ms;
    uint32_t clears_seen; /* the DTC memory's clear count acted on (its uint32 bits) */
    int32_t op_cycle;     /* -1 .. 65535 */
    int32_t alarms;
    int32_t n_status;
    int32_t n_status_bad;
    int32_t n_unknown;
    int32_t gap_ms;
    int32_t learned_gen;
    int32_t mode06_saturated;
    int32_t mode06_refused;
    uint16_t map_raw;        /* the last received values in the frames' raw units */
    int16_t rpm_raw;
    uint16_t iac_raw;
    int16_t coolant_raw;
    int16_t coolant_min_raw; /* the cycle's extremes (32767 / -32768 before its first status frame) */
    int16_t coolant_max_raw;
    uint8_t cycle_open;
    uint8_t frozen;
    uint8_t have_sensor;
    uint8_t have_status;
    uint8_t have_report;
    uint8_t last_valve;
    uint8_t last_press;
    uint8_t last_valve_low;
    uint8_t lost_failing;
    uint8_t engine_running;
    uint8_t report_pending;  /* periodic reports still to make, one bit per DTC entry (1 << IDM_DTC_VALVE ...) */
} idm_mon_i_t;

typedef struct { /* what the last call did (monitor.OUT, the small integers in 8 bits; its tick and sample are not
                 * kept: idm_mon_sample derives them from the state) */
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
    uint8_t est_bits; /* the fault estimator's D_* bits (0 while it does not run) */
} idm_mon_out_t;

typedef struct { /* the whole monitor state: the caller's, one per monitor */
    idm_mon_i_t mi;
    idm_sup_state_t sup;
    idm_ic_state_t ic; /* the data-driven detector's input check */
    idm_mfdi_state_t m_st;
    idm_mfdi_istate_t m_ist;
    idm_lda_state_t l_sf;
    idm_lda_istate_t l_si;
    idm_dtc_state_t dtc;
    float learned[IDM_MFDI_NL];   /* model-based learned values kept across cycles */
    float lda_learned[IDM_LDA_NL]; /* data-driven learned reference */
    idm_mon_out_t out;
#if IDM_WITH_ESTIMATOR
    idm_fe_t *est; /* the fault estimator's state, the caller's (idm_mon_attach_estimator); NULL = none */
#endif
} idm_mon_t;

typedef struct { /* the monitor's calibration: its own values and the blocks' constant calibrations */
    const idm_frames_cal_t *frames;
    const idm_sup_cal_t *sup;
    const idm_ic_cal_t *ic;
    const idm_mfdi_cal_t *mfdi;
    const idm_lda_cal_t *lda;
    const idm_dtc_cal_t *dtc;
    const idm_fe_cal_t *fe;        /* the fault estimator's (NULL in a build without it: IDM_FE_CAL_DEFAULT) */
    const idm_mfdi_cali_t *mfdi_i; /* the detectors' integer calibrations */
    const idm_lda_cali_t *lda_i;
    const idm_fe_cali_t *fe_i;
    int32_t sensor_id;
    int32_t status_id;
    int32_t src_valve;
    int32_t src_pressure;
    int32_t keep_learned;
    int32_t report_ms;
    int32_t stale_ms;
    int32_t estimator;            /* 1: the fault estimator runs (when attached), a DTC source if named so
                                   * (a build without it refuses 1 at idm_mon_init) */
    int32_t mid_tid[IDM_N_MON][2]; /* mode 06 (MID, TID) of each test (the deciding ones in entry order first) */
    int32_t warmup_rise_raw;      /* warm-up cycle: coolant rose at least this much [0.1 C] ... */
    int32_t warmup_min_raw;       /* ... and reached at least this [0.1 C] */
    int32_t lim[IDM_N_MON][2];    /* mode 06 limits (min, max) of each test, raw */
    int32_t row[IDM_N_MON];       /* that test's row in the DTC memory's mode 06 table */
    float g_valve;                /* mode 06 gains: a CUSUM statistic to its test's raw unit, 1 / (h scale) */
    float g_pressure;
    float g_pressure_low;
    float g_valve_low;
    float q_lda_valve;            /* the data-driven detector's latched alarm (2.00) in the raw unit */
    float q_lda_pressure;
    float ge_valve;               /* source 'estimator': the estimator's CUSUMs to their tests' raw units */
    float ge_pressure;
    float ge_pressure_low;
    float ge_valve_low;
    float q_valve_est;            /* the estimator's magnitudes to their tests' raw units, 1 / scale */
    float q_valve_low_est;
    float q_pressure_est;
} idm_mon_cal_t;

/* A fresh monitor: every block initialised, no cycle open (the DTC memory fresh; load an NVM image into m->dtc
 * and learned values into m->learned / m->lda_learned after this, before the first step). Returns the
 * IDM_MON_INIT_* bits: IDM_MON_INIT_NO_ESTIMATOR when the calibration switches the fault estimator on or names it
 * a DTC source in a build without it (IDM_WITH_ESTIMATOR 0; the monitor then runs without it: those DTCs decide
 * nothing); IDM_MON_INIT_OK otherwise. */
int32_t idm_mon_init(idm_mon_t *m, const idm_mon_cal_t *cal);
#if IDM_WITH_ESTIMATOR
/* Attach the fault estimator's state (the caller's; after idm_mon_init, before the first step) and reset it. It
 * runs while cal->estimator is 1; without one attached the monitor runs as with cal->estimator 0 (an "estimator"
 * DTC source then decides nothing). The target's RAM with and without it: sizeof(idm_fe_t) and the pointer apart. */
void idm_mon_attach_estimator(idm_mon_t *m, idm_fe_t *est);
#endif
/* One received frame: its 11-bit ID, received length, bytes (read only when dlc is 8), the 32-bit ms clock.
 * Returns the IDM_MON_EV_* bits (also in m->out.events). */
uint32_t idm_mon_step(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t frame_id, uint32_t dlc, const uint8_t *data,
                      uint32_t now_ms);
/* Notice silence (periodically): U0100 fails and the detectors freeze once the stream is silent. */
uint32_t idm_mon_tick(idm_mon_t *m, const idm_mon_cal_t *cal, uint32_t now_ms);
/* After an OBD request: notice a clear it made (the learned values go). */
uint32_t idm_mon_poll_clear(idm_mon_t *m, const idm_mon_cal_t *cal);
/* The live values the OBD handler reads, as of the last call (computed on request, before a request is handled:
 * not kept in the state, not written per frame). A value whose source has been silent for longer than the frame
 * timeout is NaN, "not available". */
void idm_mon_live(const idm_mon_t *m, const idm_mon_cal_t *cal, idm_live_f_t *lf, idm_live_i_t *li);
/* The last call's tick and sample as the detectors got them (monitor.OUT's tick, y1, y2, theta): the supervision
 * tick and the last received raw values over their units, when the last call was a sensor frame the supervision
 * accepted; else tick -1 and NaN. Derived from the state, not kept in it. Host code (host_entries.c: the host,
 * the vector runners), not one of the core's objects. */
void idm_mon_sample(const idm_mon_t *m, int32_t *tick, float *y1, float *y2, float *theta);

#endif
