/* Host-only: the training run of the host library's profile-guided build (Makefile, PGO). It drives the library's
 * entry points the way the host uses them (the batch loops of the benchmarks and the evaluation, the per-frame
 * step and tick of the bus monitor) over a frame stream it makes itself: two ignition cycles of idle at a fixed
 * operating point with pseudo-random noise, a valve fault (MAP and speed up) and a MAP sensor bias later in the
 * first cycle and early in the second, a sensor silence, bad frames (CRC, length, a repeated counter), status
 * frames with a warming coolant, other IDs and watchdog ticks (not a recorded drive: the simulator's streams are
 * the benchmarks'). The profile only tells the compiler which branches are taken how often (block order, which paths get
 * the registers); the library's results do not depend on it, bit for bit (the differential tests run on the
 * built library). The monitor's calibration is the generated one (mon_cal_default.c: the host's defaults); it steers
 * which paths the training takes, nothing else. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "batch.h"
#include "cal_default.h"
#include "frames.h"
#include "mon_cal_default.h"
#include "monitor.h"

#define N_CYCLE 12000u  /* sensor frames per ignition cycle: 60 s of 5 ms frames */
#define N_MAX 40000u    /* calls of the whole stream (frames and ticks) */

static int64_t ids[N_MAX];
static int64_t dlcs[N_MAX];
static uint8_t data[N_MAX * 8u];
static int64_t now_ms[N_MAX];
static uint32_t events[N_MAX];
static float y1s[N_MAX];
static float y2s[N_MAX];
static float ths[N_MAX];
static int32_t ticks[N_MAX];
static int32_t outs[N_MAX];
static uint32_t n_calls;
static uint32_t rng = 12345u;

static int32_t noise(int32_t amp)
{
    rng = (rng * 1103515245u) + 12345u;
    return (int32_t)((rng >> 16u) % (uint32_t)((2 * amp) + 1)) - amp;
}

static void put(int64_t id, int64_t dlc, const uint8_t *d, int64_t t)
{
    if (n_calls < N_MAX) {
        ids[n_calls] = id;
        dlcs[n_calls] = dlc;
        if (d != NULL) {
            (void)memcpy(&data[n_calls * 8u], d, 8u);
        }
        now_ms[n_calls] = t;
        n_calls++;
    }
}

static void make_stream(void)
{
    const idm_frames_cal_t *fc = &idm_frames_cal_default;
    uint8_t d[8];
    int64_t t = 0;
    int32_t cnt = 0;
    int32_t scnt = 0;
    uint32_t cyc;
    for (cyc = 0u; cyc < 2u; cyc++) {
        uint32_t k;
        for (k = 0u; k < N_CYCLE; k++) {
            bool silent = (cyc == 0u) && (k >= 5000u) && (k < 5400u); /* 2 s without sensor frames */
            if ((k % 20u) == 0u) { /* status every 100 ms: ignition on, coolant 20 -> 92 C */
                double cool = 20.0 + ((72.0 * (double)k) / (double)N_CYCLE);
                (void)idm_pack_status(fc, &idm_frames_scale_default, scnt, true, true, false, (int32_t)cyc + 1, cool,
                                      (double)k * 0.005, d);
                scnt = (scnt + 1) & 15;
                put(fc->status_id, 8, d, t);
            }
            if (!silent) {
                uint32_t on_v = (cyc == 0u) ? ((2u * N_CYCLE) / 5u) : (N_CYCLE / 10u);
                uint32_t on_p = (cyc == 0u) ? ((7u * N_CYCLE) / 10u) : (N_CYCLE / 10u);
                int32_t bias = (k > on_p) ? 180 : 0; /* +1.8 kPa on the MAP sensor */
                int32_t valve = (k > on_v) ? 1 : 0;  /* the valve opens more than commanded: MAP and speed up */
                int32_t map = 2330 + bias + (60 * valve) + noise(10);
                int32_t rpm = 3225 + (100 * valve) + noise(40);
                int32_t iac = 5030 + noise(15);
                idm_pack_sensors_raw(fc, cnt, 0, map, rpm, iac, d);
                if ((k % 401u) == 400u) {
                    d[0] ^= 0x5Au; /* a bad CRC */
                }
                put(fc->sensor_id, ((k % 997u) == 996u) ? 5 : 8, d, t);
                if ((k % 1499u) != 1498u) { /* now and then the counter repeats */
                    cnt = (cnt + 1) & 15;
                }
            }
            if ((k % 100u) == 50u) {
                put(0x321, 8, d, t); /* another ID */
            }
            if ((k % 10u) == 5u) {
                put(-1, 0, NULL, t); /* the watchdog tick */
            }
            t += 5;
        }
        for (k = 0u; k < 10u; k++) { /* ignition off for a second between the cycles */
            (void)idm_pack_status(fc, &idm_frames_scale_default, scnt, false, false, false, (int32_t)cyc + 1, 90.0, 0.0,
                                  d);
            scnt = (scnt + 1) & 15;
            put(fc->status_id, 8, d, t);
            t += 100;
        }
    }
}

static idm_mon_t mon;

int main(void);
int main(void)
{
    idm_mon_cal_t cal = idm_mon_cal_default; /* the generated calibration: the host's defaults */
    uint32_t k;
    uint32_t rep;
    uint32_t n_s = 0u;
    uint32_t sum = 0u;
    idm_mfdi_state_t mst;
    idm_mfdi_istate_t mist;
    idm_lda_state_t lsf;
    idm_lda_istate_t lsi;
    idm_ic_state_t lic;
    int64_t first[2];
    double pre[2];
    double win[2];
    double env[8];
    double pre_oth[2];
    int64_t onset[2] = {8000, 10000};
    int64_t alarms[3];
    make_stream();
    for (rep = 0u; rep < 3u; rep++) { /* the benchmarks' and the evaluation's loop */
        (void)memset(&mon, 0, sizeof(mon));
        (void)idm_mon_init(&mon, &cal);
        idm_mon_run_frames(&mon, &cal, ids, dlcs, data, now_ms, events, n_calls);
    }
    (void)memset(&mon, 0, sizeof(mon));
    (void)idm_mon_init(&mon, &cal);
    for (k = 0u; k < n_calls; k++) { /* the bus monitor: one call per frame and tick */
        uint32_t t = (uint32_t)now_ms[k];
        if (ids[k] < 0) {
            events[k] = idm_mon_tick(&mon, &cal, t);
        } else {
            events[k] = idm_mon_step(&mon, &cal, (uint32_t)ids[k], (uint32_t)dlcs[k], &data[k * 8u], t);
            idm_mon_sample(&mon, &ticks[n_s], &y1s[n_s], &y2s[n_s], &ths[n_s]);
            if (ticks[n_s] >= 0) {
                n_s++;
            }
        }
        sum += events[k];
    }
    /* the detectors alone over the samples the monitor used (host_bench.py, the evaluation's batches) */
    idm_mfdi_reset(&mst, &mist);
    idm_mfdi_run_frames(&mst, &mist, &idm_mfdi_cal_default, &idm_mfdi_cali_default, y1s, y2s, ths, ticks, outs, n_s);
    idm_lda_init(&lsf, &lsi, &idm_lda_cal_default, &idm_lda_cali_default);
    idm_ic_reset(&lic);
    idm_lda_run_frames(&lsf, &lsi, &idm_lda_cal_default, &idm_lda_cali_default, &lic, &idm_ic_cal_default, y1s, y2s,
                       ths, ticks, outs, n_s);
    if (n_s > 12000u) {
        idm_mfdi_eval_runs(&idm_mfdi_cal_default, &idm_mfdi_cali_default, y1s, y2s, ths, 12000u, 0u, 1u, onset, 2000,
                           1000, 4u, first, pre, win, env, pre_oth, false, NULL, NULL);
        idm_lda_eval_runs(&idm_lda_cal_default, &idm_lda_cali_default, &idm_ic_cal_default, y1s, y2s, ths, 12000u,
                          0u, 1u, 0, alarms);
    }
    if ((n_s < (2u * N_CYCLE) - 800u) || (sum == 0u)) { /* the stream did not reach the detectors: a broken run */
        (void)fprintf(stderr, "pgo_train: %u calls, %u samples used, event bits %u\n", n_calls, n_s, sum);
        return 1;
    }
    return 0;
}
