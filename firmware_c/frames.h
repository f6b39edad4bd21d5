/* The frame codec of dbc/idlemon.dbc for the monitor's frames (mirror of firmware_py/core/frames.py):
 * CRC-8 SAE J1850, the E2E check, the rolling counter check, scaling with round-half-up and saturation,
 * pack / unpack of EngineSensors (0x100) and EngineStatus (0x200).
 *
 * Scaled values are double, as in the Python codec (raw * factor in IEEE double): a float32 detector converts
 * them once, where the Python composition does. Scaling and overflow behaviour: idm_to_raw rounds half up
 * (floor(value / factor + 0.5)) and saturates to the signal's declared raw range; NaN gives raw_min and the
 * range flag. Never fails; a wrong length is an E2E status.
 */
#ifndef IDM_FRAMES_H
#define IDM_FRAMES_H

#include <stdbool.h>
#include <stdint.h>

#define IDM_E2E_OK ((int32_t)0)
#define IDM_E2E_WRONG_DLC ((int32_t)1)
#define IDM_E2E_WRONG_CRC ((int32_t)2)

#define IDM_CNT_OK ((int32_t)0)
#define IDM_CNT_INITIAL ((int32_t)1)
#define IDM_CNT_REPEATED ((int32_t)2)
#define IDM_CNT_LOST ((int32_t)3)
#define IDM_CNT_WRONG_SEQUENCE ((int32_t)4)

#define IDM_SENS_MAP_RANGE 1u
#define IDM_SENS_SPEED_RANGE 2u
#define IDM_SENS_IAC_RANGE 4u

#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
typedef struct {
    double factor;   /* scaled = raw * factor */
    int32_t raw_min; /* declared range on the wire */
    int32_t raw_max;
} idm_scaling_t;
#endif

typedef struct {               /* constant: from the calibration table's "frames" section */
    uint8_t crc_table[256];    /* CRC-8 table of the polynomial e2e_crc_poly */
    uint8_t crc_init;          /* e2e_crc_init */
    uint8_t crc_xorout;        /* e2e_crc_xorout */
    uint8_t dlc;               /* frame_dlc */
    uint8_t pad;
    uint16_t sensor_id;        /* EngineSensors frame ID */
    uint16_t status_id;        /* EngineStatus frame ID */
    int32_t counter_modulo;    /* e2e_counter_modulo */
    int32_t max_delta_counter; /* e2e_max_delta_counter */
} idm_frames_cal_t;

#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
typedef struct {                    /* the signals' scalings: the scaled conveniences' (frames_scaled.c, host code),
                                     * not the target's calibration (the monitor decodes raw values) */
    idm_scaling_t map;              /* kPa */
    idm_scaling_t speed;            /* rpm */
    idm_scaling_t iac;              /* % */
    idm_scaling_t coolant;          /* degC */
    idm_scaling_t time_since_start; /* s */
} idm_frames_scale_t;
#endif

#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
typedef struct {
    int32_t status; /* IDM_E2E_* */
    int32_t counter;
    int32_t range_flags; /* IDM_SENS_*_RANGE as received */
    double map_kpa;
    double speed_rpm;
    double iac_pct;
} idm_sensors_t;

typedef struct {
    int32_t status; /* IDM_E2E_* */
    int32_t counter;
    bool ignition_on;
    bool engine_running;
    bool engine_stalled;
    bool range_flag;
    int32_t operation_cycle;
    double coolant_c;
    double time_since_start_s;
} idm_status_t;

#endif

/* the CRC-8 over n bytes, the alive-counter classification and the sensor frame's encoder: host code
 * (host_entries.c); the monitor checks a frame with idm_e2e_crc */
uint8_t idm_crc8_j1850(const idm_frames_cal_t *cal, const uint8_t *data, uint32_t n, uint8_t start);
uint8_t idm_e2e_crc(const idm_frames_cal_t *cal, uint32_t frame_id, const uint8_t data[8]);
int32_t idm_counter_check(const idm_frames_cal_t *cal, int32_t prev, int32_t counter, int32_t *lost);
#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
bool idm_to_raw(double value, const idm_scaling_t *sc, int32_t *raw);
#endif

void idm_pack_sensors_raw(const idm_frames_cal_t *cal, int32_t counter, int32_t range_flags, int32_t map_raw,
                          int32_t speed_raw, int32_t iac_raw, uint8_t out[8]);
#ifndef IDM_INTEGER_ONLY /* the scaled (double) parts: not in the integer-only (fixed-point) build */
int32_t idm_pack_sensors(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, int32_t counter, double map_kpa,
                         double speed_rpm, double iac_pct, uint8_t out[8]);
void idm_unpack_sensors(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, const uint8_t *data, uint32_t len,
                        idm_sensors_t *out);
bool idm_pack_status(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, int32_t counter, bool ignition_on,
                     bool engine_running, bool engine_stalled, int32_t operation_cycle, double coolant_c,
                     double time_since_start_s, uint8_t out[8]);
void idm_unpack_status(const idm_frames_cal_t *cal, const idm_frames_scale_t *sc, const uint8_t *data, uint32_t len,
                       idm_status_t *out);

#endif

#endif
