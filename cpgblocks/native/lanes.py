"""Batch members in SIMD lanes: the generated stage code printed for ``LANES`` members at once.

Every statement of a stage (``x[3]``, ``c0_5``, ``ex0[2]``…) is printed as the same statement
over a lane index ``l`` (``x[3][l]``, ``c0_5[l]``, ``ex0[2][l]``; the shared C printer's
:func:`~cpgblocks.lowering.c_printer.lane_lines`), and the statements between two exp waves
form one ``for (l…)`` loop, which the compiler turns into vector arithmetic (divisions,
``sqrt``, ``fmax``, the exp-based ``tanh``, the guards' comparisons); each exp wave is one
``cpg_exp_v`` call over every lane of the wave, so it runs in whole vectors. The arithmetic of
a lane is the scalar code's, statement for statement (``-ffp-contract=off``), and the scalar
code's exps come from the same vector exp (``cpg_exp_v``), so a member's results equal its
single run to the bit. ``LANES`` is chosen when the library is built (``CPG_LANES``: 8 doubles
with AVX-512, 4 with AVX2, else 2; :mod:`cpgblocks.native.build`); the fixed lane C is
``fmus/native/lanes.h``. The sampled blocks run per member on the lane arrays; the input
look-up and the recording stay per member.
"""

from __future__ import annotations


def lane_functions(stage0: list[str], stage: list[str], hit: list[str],
                   update_lines: list[str]) -> list[str]:
    """``stage0_x``, ``stage_x``, ``sampler_inputs_x`` (the stage functions and a sample hit's
    evaluation around their bodies, printed over ``LANES`` lanes by
    :func:`~cpgblocks.lowering.c_printer.lane_lines`) and ``discrete_update_x`` (the sampled
    blocks' update of lane ``l``; ``update_lines``: the cases of ``discrete_update`` printed for
    the lane arrays)."""
    unused = "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t;"
    # stage_x inlined: it runs at three stages of every step (docs/performance.md)
    return [*_lane_head("void stage0_x", "double (*restrict sig)[LANES], "
                        "double (*restrict dx)[LANES], int (*restrict g)[LANES]"),
            unused, "    (void)sig; (void)dx; (void)g;",
            *stage0, "}", "",
            *_lane_head("inline void stage_x", "double (*restrict dx)[LANES]"),
            unused, "    (void)dx;",
            *stage, "}", "",
            *_lane_head("void sampler_inputs_x", "double (*restrict sig)[LANES]"),
            unused, "    (void)sig;",
            *hit, "}", "",
            "static void discrete_update_x(int i, Mem *m, int l, const double (*x)[LANES],",
            "                              const double (*p)[LANES], const double (*e)[LANES],",
            "                              double (*h)[LANES], const double (*sig)[LANES]) {",
            "    (void)m; (void)l; (void)x; (void)p; (void)e; (void)h; (void)sig;",
            "    switch (i) {", *update_lines, "    default:", "        break;", "    }", "}", ""]


def _lane_head(name: str, outputs: str) -> list[str]:
    """The first lines of the lane function ``static NAME``: the lane arrays it reads, time,
    then ``outputs``."""
    # restrict: the outputs alias no input, so every lane loop vectorises without alias checks
    return [f"static {name}(const double (*restrict x)[LANES], const double (*restrict p)[LANES],",
            "    const double (*restrict q)[LANES], const double (*restrict e)[LANES],",
            "    const double (*restrict h)[LANES], double t,",
            f"    {outputs}) {{"]


def lane_run(method: str, stages, weights, step_weights: list[str]) -> list[str]:
    """``run_METHOD_x(r, b)``: steps k0..k1-1 of the ``LANES`` members ``b[]`` in lockstep,
    the arithmetic of ``run_METHOD`` per lane (``step_weights``: the C declarations of the
    tableau's weights times ``dt``, as ``run_METHOD``'s). At the first non-finite member the
    group stops; the others go on alone (``run_METHOD``)."""
    L = _lane_setup(method, len(stages))
    L += step_weights
    L += ["    long k;",
          "    for (k = r->k0; k < r->k1; k++) {",
          "        hits_x(k, dt, r->periods, m, (const double (*)[LANES])X,",
          "               (const double (*)[LANES])P, (const double (*)[LANES])Q, &r->in, b, H,",
          "               sig);"]
    L += _lane_stages(stages)
    return L + _lane_finish(method, weights)


#: The cast of a lane array to the stage functions' read-only argument.
_CONST = "(const double (*)[LANES])"


def _lane_setup(method: str, ns: int) -> list[str]:
    """The head of ``run_METHOD_x``: the lane arrays, filled from the members' rows."""
    return [f"static void run_{method}_x(const Run *r, const int *b) {{",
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
            "    long long gf[A1(NG)];  /* first step + 1, any lane */",
            "    (void)xs;",
            "    for (int j = 0; j < NG; j++) {",
            "        gf[j] = 0;",
            "        for (int l = 0; l < LANES; l++) gc[j][l] = 0;",
            "    }",
            "    for (int l = 0; l < LANES; l++) {",
            "        prow[l] = r->P + (long)b[l] * NP;",
            "        m[l] = r->M + b[l];",
            "        hoist(prow[l], q1);",
            "        lane_put(Q, NQ, l, q1);",
            "        lane_put(P, NP, l, prow[l]);",
            "        lane_put(X, NX, l, r->X + (long)b[l] * NX);",
            "        lane_put(H, NH, l, r->H + (long)b[l] * NH);",
            "    }"]


def _lane_stages(stages) -> list[str]:
    """One step's stages over the lanes: inputs loaded where the stage's time changes, the
    first stage with the guards' counts and the recording, the later ones from their
    increments."""
    cst = _CONST
    L: list[str] = []
    last_j = None
    for si, (c, incs) in enumerate(stages):
        j = int(round(2 * c))
        if j != last_j:
            L.append(f"        load_e_x(&r->in, 2 * k + {j}, b, e);")
            last_j = j
        if si == 0:
            L += [f"        stage0_x({cst}X, {cst}P, {cst}Q, {cst}e, {cst}H, k * dt, sig, d[0], "
                  "g);",
                  # counts and first steps in one vector pass (an early-exit scan of the
                  # counts per guard cost ~4 % of a model-2 lane step)
                  "        for (int j = 0; j < NG; j++) {",
                  "            int on = 0;",
                  "            for (int l = 0; l < LANES; l++) {",
                  "                gc[j][l] += g[j][l] != 0;",
                  "                on |= g[j][l] != 0;",
                  "            }",
                  "            if (on && !gf[j]) gf[j] = k + 1;",
                  "        }",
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
    return L


def _lane_finish(method: str, weights) -> list[str]:
    """The step's update with the lanes' finiteness check, the end of the loop, and each
    member's rows written back (a member left behind goes on alone)."""
    acc = " + ".join(f"b{st} * d[{st}][i][l]" for st in range(len(weights)))
    # z[l]: NaN once a state of lane l is not finite (x * 0.0 is NaN for inf and NaN); summed
    # per lane, so the check is vector arithmetic, one comparison per lane
    return ["        double z[LANES] = {0.0};",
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
            "    merge_first_guards(r, gf);",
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
