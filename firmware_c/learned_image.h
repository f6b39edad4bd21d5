/* The model-based detector's learned values as their persistent image (mirror of
 * firmware_py/core/learned_image.py): 40 bytes, big-endian: magic "ILRN", layout version, value count, the
 * calibration fingerprint, the captures counter, the five values as float32, CRC-32. Loading checks size, magic,
 * CRC, layout, fingerprint and the values' ranges and gives zeros (nothing learned) on any failure. Never fails.
 */
#ifndef IDM_LEARNED_IMAGE_H
#define IDM_LEARNED_IMAGE_H

#include <stdint.h>

#include "model_fdi.h"

#define IDM_LEARNED_IMAGE_SIZE 40u
#define IDM_IMG_BAD_VALUE ((int32_t)6)

void idm_learned_to_image(const float values[IDM_MFDI_NL], uint32_t captures, uint32_t fingerprint,
                          uint8_t out[IDM_LEARNED_IMAGE_SIZE]);
int32_t idm_learned_from_image(const uint8_t *data, uint32_t len, uint32_t fingerprint, float values[IDM_MFDI_NL]);
uint32_t idm_learned_captures(const uint8_t *data, uint32_t len);

#endif
