/* Learned values' image (see learned_image.h; the layout byte by byte: the Python module's docstring). */
#include "learned_image.h"

#include <string.h>

#include "csem.h"
#include "dtc.h"

#define LAYOUT_VERSION 2u
#define HEAD_SIZE 16u
#define L_VALID 3

static const uint8_t lrn_magic[4] = {0x49u, 0x4Cu, 0x52u, 0x4Eu}; /* "ILRN" */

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

void idm_learned_to_image(const float values[IDM_MFDI_NL], uint32_t captures, uint32_t fingerprint,
                          uint8_t out[IDM_LEARNED_IMAGE_SIZE])
{
    uint32_t i;
    (void)memcpy(out, lrn_magic, 4u);
    out[4] = (uint8_t)LAYOUT_VERSION;
    out[5] = (uint8_t)IDM_MFDI_NL;
    out[6] = 0u;
    out[7] = 0u;
    lrn_put32(&out[8], fingerprint);
    lrn_put32(&out[12], captures);
    for (i = 0u; i < (uint32_t)IDM_MFDI_NL; i++) {
        uint32_t bits;
        (void)memcpy((void *)&bits, (const void *)&values[i], 4u); /* the float's IEEE bits */
        lrn_put32(&out[HEAD_SIZE + (4u * i)], bits);
    }
    lrn_put32(&out[IDM_LEARNED_IMAGE_SIZE - 4u], idm_crc32(out, IDM_LEARNED_IMAGE_SIZE - 4u, 0u));
}

static bool values_ok(const float v[IDM_MFDI_NL])
{
    /* |value| limits per entry (L_VALID is 0 or 1 instead) */
    static const float limits[IDM_MFDI_NL] = {145.0f, 20.0f, 20.0f, 1.0f, 0.5f};
    bool ok = true;
    int32_t i;
    for (i = 0; i < IDM_MFDI_NL; i++) {
        float x = v[i];
        if (!idm_isfinite_f(x)) {
            ok = false;
        } else if (i == L_VALID) {
            if ((x != 0.0f) && (x != 1.0f)) {
                ok = false;
            }
        } else if ((x > limits[i]) || (x < -limits[i])) {
            ok = false;
        } else {
            /* in range */
        }
    }
    return ok;
}

int32_t idm_learned_from_image(const uint8_t *data, uint32_t len, uint32_t fingerprint, float values[IDM_MFDI_NL])
{
    int32_t status = IDM_IMG_OK;
    float v[IDM_MFDI_NL];
    int32_t i;
    (void)memset(v, 0, sizeof(v));
    if (len == 0u) {
        status = IDM_IMG_EMPTY;
    } else if ((len < 4u) || (memcmp(data, lrn_magic, 4u) != 0)) {
        status = IDM_IMG_BAD_MAGIC;
    } else if (len != IDM_LEARNED_IMAGE_SIZE) {
        status = IDM_IMG_BAD_SIZE;
    } else if (idm_crc32(data, len - 4u, 0u) != lrn_get32(&data[len - 4u])) {
        status = IDM_IMG_BAD_CRC;
    } else if ((data[4] != (uint8_t)LAYOUT_VERSION) || (data[5] != (uint8_t)IDM_MFDI_NL) ||
               (lrn_get32(&data[8]) != fingerprint)) {
        status = IDM_IMG_FOREIGN;
    } else {
        for (i = 0; i < IDM_MFDI_NL; i++) {
            uint32_t bits = lrn_get32(&data[HEAD_SIZE + (4u * (uint32_t)i)]);
            (void)memcpy((void *)&v[i], (const void *)&bits, 4u);
        }
        if (!values_ok(v)) {
            status = IDM_IMG_BAD_VALUE;
            (void)memset(v, 0, sizeof(v));
        }
    }
    for (i = 0; i < IDM_MFDI_NL; i++) {
        values[i] = v[i];
    }
    return status;
}

uint32_t idm_learned_captures(const uint8_t *data, uint32_t len)
{
    uint32_t n = 0u;
    if ((len == IDM_LEARNED_IMAGE_SIZE) && (memcmp(data, lrn_magic, 4u) == 0)) {
        n = lrn_get32(&data[12]);
    }
    return n;
}
