/* Learned values' image (see learned_image.h; the layout byte by byte: the Python module's docstring). */
#include "learned_image.h"

#include <string.h>

#include "csem.h"
#include "dtc.h"

#define LAYOUT_VERSION 3u
#define HEAD_SIZE 20u
#define V2_VERSION 2u
#define V2_HEAD_SIZE 16u
#define L_VALID 3
#define E_VALID (IDM_LEARNED_E0 + IDM_FE_L_VALID)

const uint8_t idm_learned_magic[4] = {0x49u, 0x4Cu, 0x52u, 0x4Eu}; /* "ILRN" */

static void lrn_put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)((v >> 24u) & 0xFFu);
    p[1] = (uint8_t)((v >> 16u) & 0xFFu);
    p[2] = (uint8_t)((v >> 8u) & 0xFFu);
    p[3] = (uint8_t)(v & 0xFFu);
}

static uint32_t lrn_get32(const uint8_t *p)
{
    return ((uint32_t)p[0] << 24u) | ((uint32_t)p[1] << 16u) | ((uint32_t)p[2] << 8u) | (uint32_t)p[3];
}

void idm_learned_to_image(const float values[IDM_LEARNED_NV], uint32_t captures, uint32_t fingerprint,
                          uint32_t e_fingerprint, uint8_t out[IDM_LEARNED_IMAGE_SIZE])
{
    uint32_t i;
    (void)memcpy(out, idm_learned_magic, 4u);
    out[4] = (uint8_t)LAYOUT_VERSION;
    out[5] = (uint8_t)IDM_LEARNED_NV;
    out[6] = 0u;
    out[7] = 0u;
    lrn_put32(&out[8], fingerprint);
    lrn_put32(&out[12], captures);
    lrn_put32(&out[16], e_fingerprint);
    for (i = 0u; i < (uint32_t)IDM_LEARNED_NV; i++) {
        uint32_t bits;
        (void)memcpy((void *)&bits, (const void *)&values[i], 4u); /* the float's IEEE bits */
        lrn_put32(&out[HEAD_SIZE + (4u * i)], bits);
    }
    lrn_put32(&out[IDM_LEARNED_IMAGE_SIZE - 4u], idm_crc32(out, IDM_LEARNED_IMAGE_SIZE - 4u, 0u));
}

/* another layout or value count than the image's size says */
static bool lrn_foreign(const uint8_t *data, bool v2)
{
    bool foreign;
    if (v2) {
        foreign = data[5] != (uint8_t)IDM_MFDI_NL;
    } else {
        foreign = (data[4] != (uint8_t)LAYOUT_VERSION) || (data[5] != (uint8_t)IDM_LEARNED_NV);
    }
    return foreign;
}

static bool values_ok(const float v[IDM_LEARNED_NV])
{
    /* |value| limits per entry (the L_VALIDs are 0 or 1 instead); the estimator's: its state layout's ranges. A
     * value is finite and within its limit when |x| <= m (false for NaN and +/-inf), a flag when it equals 0 or 1
     * (-0 too; false for NaN and inf): the same answer as testing finiteness first */
    static const float limits[IDM_LEARNED_NV] = {145.0f, 20.0f, 20.0f, 1.0f, 0.5f, 0.5f, 15.0f, 100.0f, 1.0f};
    bool ok = true;
    int32_t i;
    for (i = 0; i < IDM_LEARNED_NV; i++) {
        float x = v[i];
        if ((i == L_VALID) || (i == E_VALID)) {
            if ((x != 0.0f) && (x != 1.0f)) {
                ok = false;
            }
        } else if (!(IDM_FABSF(x) <= limits[i])) {
            ok = false;
        } else {
            /* in range */
        }
    }
    return ok;
}

int32_t idm_learned_from_image(const uint8_t *data, uint32_t len, uint32_t fingerprint, uint32_t e_fingerprint,
                               float values[IDM_LEARNED_NV])
{
    int32_t status = IDM_IMG_OK;
    float v[IDM_LEARNED_NV];
    int32_t i;
    (void)memset(v, 0, sizeof(v));
    if (len == 0u) {
        status = IDM_IMG_EMPTY;
    } else if ((len < 4u) || (memcmp(data, idm_learned_magic, 4u) != 0)) {
        status = IDM_IMG_BAD_MAGIC;
    } else {
        bool v2 = (len == IDM_LEARNED_IMAGE_V2_SIZE) && (data[4] == (uint8_t)V2_VERSION);
        if ((len != IDM_LEARNED_IMAGE_SIZE) && !v2) {
            status = IDM_IMG_BAD_SIZE;
        } else if (idm_crc32(data, len - 4u, 0u) != lrn_get32(&data[len - 4u])) {
            status = IDM_IMG_BAD_CRC;
        } else if (lrn_foreign(data, v2)) {
            status = IDM_IMG_FOREIGN;
        } else if (lrn_get32(&data[8]) != fingerprint) {
            status = IDM_IMG_FOREIGN;
        } else {
            uint32_t head = HEAD_SIZE;
            int32_t n = IDM_LEARNED_NV;
            if (v2) {
                head = V2_HEAD_SIZE;
                n = IDM_MFDI_NL;
            }
            for (i = 0; i < n; i++) {
                uint32_t bits = lrn_get32(&data[head + (4u * (uint32_t)i)]);
                (void)memcpy((void *)&v[i], (const void *)&bits, 4u);
            }
            if (!values_ok(v)) {
                status = IDM_IMG_BAD_VALUE;
                (void)memset(v, 0, sizeof(v));
            } else if (v2) {
                status = IDM_IMG_NO_ESTIMATOR;
            } else if (lrn_get32(&data[16]) != e_fingerprint) {
                status = IDM_IMG_ESTIMATOR_FOREIGN;
                for (i = IDM_LEARNED_E0; i < IDM_LEARNED_NV; i++) {
                    v[i] = 0.0f;
                }
            } else {
                /* the whole image */
            }
        }
    }
    for (i = 0; i < IDM_LEARNED_NV; i++) {
        values[i] = v[i];
    }
    return status;
}
