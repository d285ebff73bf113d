"""Batch members in SIMD lanes: the generated stage code rewritten for ``LANES`` members at once.

Every statement of a stage (``x[3]``, ``c0_5``, ``ex0[2]``…) becomes the same statement over a
lane index ``l`` (``x[3][l]``, ``c0_5[l]``, ``ex0[2][l]``), and the statements between two exp
waves form one ``for (l…)`` loop, which the compiler turns into vector arithmetic (divisions,
``sqrt``, ``fmax``, the exp-based ``tanh``, the guards' comparisons); each exp wave is one
``cpg_exp_v`` call over every lane of the wave, so it runs in whole vectors. The arithmetic of a
lane is the scalar code's, statement for statement (``-ffp-contract=off``), and the scalar code's
exps come from the same vector exp (``cpg_exp_v``), so a member's results equal its single run to
the bit. ``LANES`` is chosen when the library is built (``CPG_LANES``: 8 doubles with AVX-512, 4
with AVX2, else 2; :mod:`cpgblocks.native.build`). The sampled blocks' twins run per member on
the lane arrays; the input look-up and the recording stay per member.
"""

from __future__ import annotations

import re

from cpgblocks.lowering.integrators import c_step_weights

#: Members per lane group where the build does not choose (``CPG_LANES``): two doubles, SSE2.
DEFAULT_LANES = 2

_ARRAY = re.compile(r"\b(x|p|q|e|h|sig|dx|g|ea\w+|ex\w+)\[(\d+)\]")
_TEMP = re.compile(r"\b(c\w+_\d+)\b")
_DECL = re.compile(r"^\s*double (ea\w+)\[(\d+)\], (ex\w+)\[(\d+)\];$")
_WAVE = re.compile(r"^\s*cpg_exp_v\((\w+) \+ (\d+), (\w+) \+ (\d+), (\d+)\);$")
_CONST = re.compile(r"^\s*const double (c\w+_\d+) = (.*);$")
_ASSIGN = re.compile(r"^\s*([\w]+\[\d+\]) = (.*);$")


def lane_body(lines: list[str]) -> list[str]:
    """The statements of a stage function (``_cse_lines``) over ``LANES`` lanes."""
    segments: list[list[str]] = [[]]
    out: list[str] = []
    for ln in lines:
        if m := _DECL.match(ln):
            out.append(f"    double {m[1]}[{m[2]}][LANES], {m[3]}[{m[4]}][LANES];")
        elif m := _WAVE.match(ln):
            segments.append([f"    exp_x(&{m[1]}[{m[2]}][0], &{m[3]}[{m[4]}][0], "
                             f"{m[5]} * LANES);"])
            segments.append([])
        elif m := _CONST.match(ln):
            segments[-1].append(f"double {m[1]} = {_lanes(m[2])};")
        elif m := _ASSIGN.match(ln):
            segments[-1].append(f"{_lanes(m[1])} = {_lanes(m[2])};")
        else:
            raise ValueError(f"lanes: unexpected line in the stage code: {ln!r}")
    # a temporary is local to its loop unless a later loop reads it
    defined: dict[str, int] = {}
    shared: set[str] = set()
    for i, seg in enumerate(segments):
        for st in seg:
            for name in _TEMP.findall(st.split(" = ", 1)[-1]):
                if defined.get(name, i) != i:
                    shared.add(name)
            if m := re.match(r"double (c\w+_\d+) =", st):
                defined[m[1]] = i
    for seg in segments:
        if seg and seg[0].lstrip().startswith("exp_x"):
            out += seg
            continue
        if not seg:
            continue
        body = []
        for st in seg:
            m = re.match(r"double (c\w+_\d+) = (.*)$", st)
            if m and m[1] in shared:
                out.append(f"    double {m[1]}[LANES];")
                st = f"{m[1]}[l] = {m[2]}"
            body.append(_TEMP.sub(lambda t: f"{t[1]}[l]" if t[1] in shared else t[1], st))
        out.append("    for (int l = 0; l < LANES; l++) {")
        out += [f"        {st}" for st in body]
        out.append("    }")
    return out


def _lanes(expr: str) -> str:
    return _calls(_ARRAY.sub(lambda m: f"{m[1]}[{m[2]}][l]", expr))


# ``||``/``&&`` of comparisons as ``|``/``&``: the same 0/1 (both sides are pure), and no branch
# that would keep the loop from vectorising
_RENAMES = (("cpg_tanh_e(", "tanh_e_x("), ("cpg_max(", "max_x("), ("cpg_min(", "min_x("),
            ("fmax(", "max_x("), ("fmin(", "min_x("), (" || ", " | "), (" && ", " & "))


def _calls(expr: str) -> str:
    for a, b in _RENAMES:
        expr = expr.replace(a, b)
    return expr


def lane_functions(stage0_lines: list[str], stage_lines: list[str], hit_lines: list[str],
                   twin_lines: list[str]) -> list[str]:
    """``stage0_x``, ``stage_x``, ``sampler_inputs_x`` (the stage functions and a sample hit's
    evaluation over ``LANES`` lanes) and ``twin_update_x`` (the twins' update of lane ``l``;
    ``twin_lines``: the cases of ``twin_update`` printed for the lane arrays)."""
    # restrict: the outputs alias no input, so every lane loop vectorises without alias checks
    args = ("const double (*restrict x)[LANES], const double (*restrict p)[LANES],\n"
            "    const double (*restrict q)[LANES], const double (*restrict e)[LANES],\n"
            "    const double (*restrict h)[LANES], double t")
    unused = "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t;"
    # stage_x inlined (three calls per step): the call costs a quarter of a model-1 lane step
    return ["#ifndef CPG_LANES", f"#define CPG_LANES {DEFAULT_LANES}", "#endif",
            "#define LANES CPG_LANES", "", *_HELPERS.splitlines(),
            f"static void stage0_x({args},\n    double (*restrict sig)[LANES], "
            "double (*restrict dx)[LANES], int (*restrict g)[LANES]) {",
            unused, "    (void)sig; (void)dx; (void)g;",
            *lane_body(stage0_lines), "}", "",
            f"static inline void stage_x({args},\n    double (*restrict dx)[LANES]) {{",
            unused, "    (void)dx;",
            *lane_body(stage_lines), "}", "",
            f"static void sampler_inputs_x({args},\n    double (*restrict sig)[LANES]) {{",
            unused, "    (void)sig;",
            *lane_body(hit_lines), "}", "",
            "static void twin_update_x(int i, Mem *m, int l, const double (*x)[LANES],",
            "                          const double (*p)[LANES], const double (*e)[LANES],",
            "                          double (*h)[LANES], const double (*sig)[LANES]) {",
            "    (void)m; (void)l; (void)x; (void)p; (void)e; (void)h; (void)sig;",
            "    switch (i) {", *twin_lines, "    default:", "        break;", "    }", "}", ""]


_HELPERS = r"""
/* The selections of cpg_math.h as bit masks: the compiler would sink a ternary's division into
 * a branch, and a loop with a branch does not vectorise. Same operations, same values. */
static inline double select_x(int c, double a, double b) {
    uint64_t m = -(uint64_t)c, ia, ib;
    memcpy(&ia, &a, sizeof ia);
    memcpy(&ib, &b, sizeof ib);
    ia = (ia & m) | (ib & ~m);
    memcpy(&a, &ia, sizeof a);
    return a;
}
/* A wave over every lane; not inlined, so the arrays stay plain memory for the lane loops. */
static __attribute__((noinline)) void exp_x(const double *x, double *y, int n) {
    cpg_exp_v(x, y, n);
}
static inline double max_x(double a, double b) { return select_x(b > a, b, a); }
static inline double min_x(double a, double b) { return select_x(b < a, b, a); }
static inline double tanh_e_x(double x, double e) {
    const double ax = fabs(x), a2 = ax * ax;
    const double small = ax * (1.0 + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0 +
                                                                  a2 * (62.0 / 2835.0)))));
    const double large = 1.0 - 2.0 / (e + 1.0);
    return copysign(select_x(ax < 0.015625, small, large), x);
}
"""

LANE_RUNTIME = r"""
static inline void load_e_x(const Inputs *in, long idx, const int *b, double (*e)[LANES]) {
    for (int i = 0; i < NE; i++)
        for (int l = 0; l < LANES; l++)
            e[i][l] = in->E[in->e_off[i] + idx * in->e_ts[i] + (long)b[l] * in->e_bs[i]];
}

/* One member's column of lane arrays into a scalar row, and back. */
static inline void lane_get(const double (*a)[LANES], int n, int l, double *row) {
    for (int i = 0; i < n; i++) row[i] = a[i][l];
}
static inline void lane_put(double (*a)[LANES], int n, int l, const double *row) {
    for (int i = 0; i < n; i++) a[i][l] = row[i];
}

/* The lane row of value j of the record() layout (states, signals, inputs, held). */
static inline const double *lane_value(int j, const double (*x)[LANES],
                                       const double (*sig)[LANES], const double (*e)[LANES],
                                       const double (*h)[LANES]) {
    if (j < NX) return x[j];
    if (j < NX + NSIG) return sig[j - NX];
    if (j < NX + NSIG + NE) return e[j - NX - NSIG];
    return h[j - NX - NSIG - NE];
}
""".splitlines()


def lane_run(method: str, stages, weights) -> list[str]:
    """``run_METHOD_x(r, b)``: steps k0..k1-1 of the ``LANES`` members ``b[]`` in lockstep,
    the arithmetic of ``run_METHOD`` per lane. At the first non-finite member the group stops;
    the others go on alone (``run_METHOD``)."""
    ns = len(stages)
    L = [f"static void run_{method}_x(const Run *r, const int *b) {{",
         "    const double dt = r->dt;",
         "    double X[A1(NX)][LANES], P[A1(NP)][LANES], Q[A1(NQ)][LANES];",
         "    double H[A1(NH)][LANES] = {{0.0}};  /* defined even without held values */",
         "    double sig[A1(NSIG)][LANES], e[A1(NE)][LANES], xs[A1(NX)][LANES];",
         f"    double d[{ns}][A1(NX)][LANES];",
         "    int g[A1(NG)][LANES];",
         "    double q1[A1(NQ)];",
         "    const double *prow[LANES];",
         "    Mem *m[LANES];",
         "    long long gc[A1(NG)][LANES];  /* per lane: the counting loop vectorises */",
         "    (void)xs;",
         "    for (int j = 0; j < NG; j++)",
         "        for (int l = 0; l < LANES; l++) gc[j][l] = 0;",
         "    for (int l = 0; l < LANES; l++) {",
         "        prow[l] = r->P + (long)b[l] * NP;",
         "        m[l] = r->M + b[l];",
         "        hoist(prow[l], q1);",
         "        lane_put(Q, NQ, l, q1);",
         "        lane_put(P, NP, l, prow[l]);",
         "        lane_put(X, NX, l, r->X + (long)b[l] * NX);",
         "        lane_put(H, NH, l, r->H + (long)b[l] * NH);",
         "    }"]
    L += c_step_weights(method)
    L += ["    long k;",
          "    for (k = r->k0; k < r->k1; k++) {",
          "        hits_x(k, dt, r->periods, m, (const double (*)[LANES])X,",
          "               (const double (*)[LANES])P, (const double (*)[LANES])Q, &r->in, b, H,",
          "               sig);"]
    cst = ("(const double (*)[LANES])")
    last_j = None
    for si, (c, incs) in enumerate(stages):
        j = int(round(2 * c))
        if j != last_j:
            L.append(f"        load_e_x(&r->in, 2 * k + {j}, b, e);")
            last_j = j
        if si == 0:
            L += [f"        stage0_x({cst}X, {cst}P, {cst}Q, {cst}e, {cst}H, k * dt, sig, d[0], "
                  "g);",
                  "        for (int j = 0; j < NG; j++)",
                  "            for (int l = 0; l < LANES; l++) gc[j][l] += g[j][l] != 0;",
                  "        if (r->nrec && k % r->rec_every == 0) {",
                  "            for (int i = 0; i < r->nrec; i++) {",
                  f"                const double *v = lane_value(r->rec_idx[i], {cst}X, "
                  f"{cst}sig, {cst}e, {cst}H);",
                  "                double *out = r->REC + ((long)i * r->T + k / r->rec_every)"
                  " * r->nb;",
                  "                for (int l = 0; l < LANES; l++) out[b[l]] = v[l];",
                  "            }",
                  "        }"]
        else:
            inc = " + ".join(f"w{st}_{si} * d[{st}][i][l]" for st, w in incs)
            L += ["        for (int i = 0; i < NX; i++)",
                  "            for (int l = 0; l < LANES; l++)",
                  f"                xs[i][l] = X[i][l] + {inc};",
                  f"        stage_x({cst}xs, {cst}P, {cst}Q, {cst}e, {cst}H, (k + {c!r}) * dt, "
                  f"d[{si}]);"]
    acc = " + ".join(f"b{st} * d[{st}][i][l]" for st in range(len(weights)))
    # z[l]: NaN once a state of lane l is not finite (x * 0.0 is NaN for inf and NaN); summed
    # per lane, so the check is vector arithmetic, one comparison per lane
    L += ["        double z[LANES] = {0.0};",
          "        for (int i = 0; i < NX; i++)",
          "            for (int l = 0; l < LANES; l++) {",
          f"                X[i][l] = X[i][l] + {acc};",
          "                z[l] += X[i][l] * 0.0;",
          "            }",
          "        int ok = 1;",
          "        for (int l = 0; l < LANES; l++) ok &= z[l] == z[l];",
          "        if (!ok) { k++; break; }",
          "    }",
          "    for (int j = 0; j < NG; j++)",
          "        for (int l = 0; l < LANES; l++) r->G[j] += gc[j][l];",
          "    for (int l = 0; l < LANES; l++) {",
          "        double *xr = r->X + (long)b[l] * NX, *hr = r->H + (long)b[l] * NH;",
          "        lane_get(X, NX, l, xr);",
          "        lane_get(H, NH, l, hr);",
          "        if (!finite_all(xr)) { r->bad[b[l]] = k; continue; }",
          "        if (k < r->k1) {",
          "            Run rest = *r;",
          "            rest.k0 = k;",
          f"            run_{method}(&rest, b[l]);",
          "        } else if (k == r->n_total) {",
          "            hoist(prow[l], q1);",
          "            finish(r, b[l], xr, prow[l], q1, hr, m[l]);",
          "        }",
          "    }",
          "}", ""]
    return L
