/* The model's tables and sizes (config.h) as the data the runtime reads (model_info.h).
 * Compiled with each model's config.h; the runtime itself never includes it. */
#include <math.h>
#include <stddef.h>

#include "model.h"

static const ModelVariable variables[NV] = MODEL_VARIABLES;
static const unsigned int state_vrs[NX_ALLOC] = STATE_VRS;
static const unsigned int derivative_vrs[NX_ALLOC] = DERIVATIVE_VRS;
static const unsigned int jac_row_vrs[NJR_ALLOC] = JAC_ROW_VRS;
static const unsigned int jac_col_vrs[NJC_ALLOC] = JAC_COL_VRS;
static const double sample_periods[NS_ALLOC] = SAMPLE_PERIODS;
static const unsigned int guard_vrs[NG_ALLOC] = GUARD_VRS;

const ModelInfo model_info = {
    INSTANTIATION_TOKEN, NV, NX, NJ_ROWS, NJ_COLS, N_SAMPLERS, NG,
    variables, state_vrs, derivative_vrs, jac_row_vrs, jac_col_vrs, sample_periods, guard_vrs,
    sizeof(ModelData), offsetof(ModelData, v), offsetof(ModelData, t0),
    offsetof(ModelData, sample_k), offsetof(ModelData, g), offsetof(ModelData, prepared),
};
