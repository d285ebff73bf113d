/* Whether libmvec's two-lane vector exp links here (cpgblocks.lowering.c_compiler): the C back
 * ends then batch their exp waves through it. */
#include <emmintrin.h>
__m128d _ZGVbN2v_exp(__m128d x);
__m128d probe(__m128d x);
__m128d probe(__m128d x) { return _ZGVbN2v_exp(x); }
