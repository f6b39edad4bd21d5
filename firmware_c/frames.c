/* Frame codec (see frames.h). */
#include "frames.h"

#include "csem.h"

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
