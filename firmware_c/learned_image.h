/* The learned values of the model-based detector and the fault estimator as their persistent image (mirror of
 * firmware_py/core/learned_image.py): 60 bytes, big-endian: magic "ILRN", layout version 3, value count, the
 * model-based calibration's fingerprint, the captures counter, the estimator calibration's fingerprint, the nine
 * values as float32 (IDM_MFDI_NL model-based, then IDM_FE_NL estimator's from IDM_LEARNED_E0), CRC-32. Loading
 * checks size, magic, CRC, layout, fingerprints and the values' ranges and gives zeros (nothing learned) on any
 * failure; a layout 2 image (40 bytes, the model-based values only) gives its values and IDM_IMG_NO_ESTIMATOR, an
 * estimator fingerprint of another calibration the model-based values and IDM_IMG_ESTIMATOR_FOREIGN. Never fails.
 */
#ifndef IDM_LEARNED_IMAGE_H
#define IDM_LEARNED_IMAGE_H

#include <stdint.h>

#include "fault_estimator.h"
#include "model_fdi.h"

#define IDM_LEARNED_E0 IDM_MFDI_NL
#define IDM_LEARNED_NV 9 /* IDM_MFDI_NL + IDM_FE_NL */
#define IDM_LEARNED_IMAGE_SIZE 60u
#define IDM_LEARNED_IMAGE_V2_SIZE 40u
#define IDM_IMG_BAD_VALUE ((int32_t)6)
#define IDM_IMG_NO_ESTIMATOR ((int32_t)7)
#define IDM_IMG_ESTIMATOR_FOREIGN ((int32_t)8)

void idm_learned_to_image(const float values[IDM_LEARNED_NV], uint32_t captures, uint32_t fingerprint,
                          uint32_t e_fingerprint, uint8_t out[IDM_LEARNED_IMAGE_SIZE]);
int32_t idm_learned_from_image(const uint8_t *data, uint32_t len, uint32_t fingerprint, uint32_t e_fingerprint,
                               float values[IDM_LEARNED_NV]);
/* the image's magic, "ILRN" */
extern const uint8_t idm_learned_magic[4];
/* the captures counter of an image of either layout (0: not an image); host code (host_entries.c) */
uint32_t idm_learned_captures(const uint8_t *data, uint32_t len);

#endif
