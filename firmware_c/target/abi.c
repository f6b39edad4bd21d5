/* Host-only: the sizes of the C structs, so the Python tests check them against the declared layouts. */
#include <stddef.h>
#include <stdint.h>

#include "cal_default.h"
#include "cusum.h"
#include "dtc.h"
#include "frames.h"
#include "input_check.h"
#include "supervision.h"
#include "monitor.h"
#include "uds_service.h"

size_t idm_abi_size(int32_t which);

size_t idm_abi_size(int32_t which)
{
    size_t n = 0u;
    switch (which) {
    case 0: n = sizeof(idm_sup_state_t); break;
    case 1: n = sizeof(idm_sup_cal_t); break;
    case 2: n = sizeof(idm_ic_state_t); break;
    case 3: n = sizeof(idm_ic_cal_t); break;
    case 4: n = sizeof(idm_cusum_state_t); break;
    case 5: n = sizeof(idm_cusum_cal_t); break;
    case 6: n = sizeof(idm_dtc_state_t); break;
    case 7: n = sizeof(idm_dtc_cal_t); break;
    case 8: n = sizeof(idm_frames_cal_t); break;
    case 9: n = sizeof(idm_sensors_t); break;
    case 10: n = sizeof(idm_status_t); break;
    case 30: n = sizeof(idm_obd_cal_t); break;
    case 31: n = sizeof(idm_live_f_t); break;
    case 32: n = sizeof(idm_live_i_t); break;
    case 40: n = sizeof(idm_mon_t); break;
    case 41: n = sizeof(idm_mon_cal_t); break;
    default: n = 0u; break;
    }
    return n;
}
