"""C source of the native simulation loop, generated from a :class:`FusedSystem`.

The expressions are those of the Python path (:mod:`cpgblocks.python_backend.codegen`): every
signal, derivative and guard fully expanded, parameter-only subexpressions hoisted out of the loop
(:class:`~cpgblocks.lowering.hoisting.ParameterHoist`) and common subexpressions eliminated
(``sympy.cse``). They are printed with the C printer the FMUs use
(:mod:`cpgblocks.lowering.c_printer`), and sampled blocks use the hand-written C twins
(``fmus/sampled``) through the same twin generators (:mod:`cpgblocks.lowering.sampled_twins`).

Layout, per batch member: ``x[NX]`` states, ``p[NP]`` parameters, ``q[NQ]`` hoisted invariants,
``e[NE]`` external inputs (loaded per stage from the half-step grid), ``h[NH]`` held outputs of
sampled blocks, ``sig[NSIG]`` signals and the twins' discrete state ``m->d``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import sympy as sp

from cpgblocks import lowering, native
from cpgblocks.core import functions
from cpgblocks.core.compile import FusedSystem, SampledInfo
from cpgblocks.core.errors import SimulationError
from cpgblocks.core.run import METHODS
from cpgblocks.lowering.c_printer import CPrinter
from cpgblocks.lowering.digest import generator_digest, structure_lines
from cpgblocks.lowering.exp_batch import ExpBatch
from cpgblocks.lowering.hoisting import ParameterHoist, cse_statements
from cpgblocks.lowering.integrators import TABLEAUX, c_step_weights
from cpgblocks.lowering.sampled_twins import SAMPLED_TWINS, sampled_param_index
from cpgblocks.native.lanes import LANE_RUNTIME, lane_functions, lane_run

#: C integer code of each method in ``cpg_run``.
METHOD_CODE = {m: i for i, m in enumerate(METHODS)}


def source_key(system: FusedSystem, twins: bool) -> str:
    """What :func:`generate_c` reads, as a digest: the fused system and the generator."""
    # this package and the lowering layer: a new generator module is covered without a list
    parts = [generator_digest(native, lowering, functions), f"twins={twins}"]
    parts += structure_lines(system)
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


@dataclass
class NativeSource:
    """Generated C text and what the Python side needs to drive it."""

    text: str
    twins: bool  # sampled blocks run in C (their twins); else from Python between hits
    n_sampled: int


class _NativeTwinHost:
    """Where the twin generators find values, in the native layout (a :class:`TwinHost`);
    ``lane`` = ``"[l]"``: in the lane arrays of ``twin_update_x``."""

    def __init__(self, where: dict[sp.Symbol, str], system: FusedSystem, lane: str = ""):
        self.where = where
        self.system = system
        self.lane = lane

    def read(self, sym: sp.Symbol) -> str:
        return self.where[sym] + self.lane

    def param_c(self, info: SampledInfo, pname: str) -> str:
        j = sampled_param_index(self.system, info, pname)
        if j is None:
            raise SimulationError(f"native: no parameter {info.path}.{pname} for a sampled block")
        return f"p[{j}]{self.lane}"


def _cse_block(finals: list[tuple[str, sp.Expr]], printer, tag: str) -> list[str]:
    return cse_statements(finals, printer, tag, temporary="    const double {name} = {expr};",
                          final="    {name} = {expr};")


def _cse_lines(finals: list[tuple[str, sp.Expr]], printer, tag: str) -> list[str]:
    """``finals`` as C, their exps batched in waves of ``cpg_exp_v`` (as the FMUs' of
    ``cpg_exp_n``, but every exp from the vector exp the SIMD lanes use), then the expressions
    themselves, common subexpressions eliminated within each block."""
    batch = ExpBatch()
    items = [(name, batch.extract(e)[0]) for name, e in finals]
    waves, pos = batch.waves()
    ren = {batch.symbols[k]: sp.Symbol(f"ex{tag}[{j}]", real=True) for k, j in pos.items()}
    out = [f"    double ea{tag}[{len(pos)}], ex{tag}[{len(pos)}];"] if pos else []
    for w, wave in enumerate(waves):
        args = [(f"ea{tag}[{pos[k]}]", batch.args[k].xreplace(ren)) for k in wave]
        out += _cse_block(args, printer, f"{tag}w{w}")
        first = pos[wave[0]]
        out.append(f"    cpg_exp_v(ea{tag} + {first}, ex{tag} + {first}, {len(wave)});")
    return out + _cse_block([(n, e.xreplace(ren)) for n, e in items], printer, tag)


def generate_c(system: FusedSystem, twins: bool = True) -> NativeSource:
    """The C translation unit for ``system`` (see the module docstring)."""
    printer = CPrinter()
    derivs, expanded = system.expanded
    nx, np_, ne = len(system.states), len(system.params), len(system.inputs)
    nh, nsig, ng = len(system.held), len(system.signals), len(system.guards)

    where: dict[sp.Symbol, str] = {}
    for i, s in enumerate(system.states):
        where[s.symbol] = f"x[{i}]"
    for j, p in enumerate(system.params):
        where[p.symbol] = f"p[{j}]"
    for j, s in enumerate(system.inputs):
        where[s.symbol] = f"e[{j}]"
    for j, s in enumerate(system.held):
        where[s.symbol] = f"h[{j}]"
    rep = {s: sp.Symbol(c, real=True) for s, c in where.items()}
    rep[system.t] = sp.Symbol("t", real=True)
    for j, s in enumerate(system.signals):
        where[s.symbol] = f"sig[{j}]"

    hoist = ParameterHoist({p.symbol for p in system.params})

    def prep(e):
        return hoist(sp.sympify(e))

    stage0 = ([(f"sig[{j}]", prep(expanded[s.symbol])) for j, s in enumerate(system.signals)]
              + [(f"dx[{i}]", prep(d)) for i, d in enumerate(derivs)]
              + [(f"g[{k}]", prep(g.xreplace(expanded))) for k, (_, g) in
                 enumerate(system.guards)])
    stage = [(f"dx[{i}]", prep(d)) for i, d in enumerate(derivs)]
    # What a sample hit evaluates: only the signals the sampled blocks read
    sig_index = {s.symbol: j for j, s in enumerate(system.signals)}
    read = sorted({sig_index[sym] for s in system.sampled for syms in s.inputs.values()
                   for sym in syms if sym in sig_index})
    sampler_in = [(f"sig[{j}]", prep(expanded[system.signals[j].symbol])) for j in read]
    qrep = {sym: sp.Symbol(f"q[{i}]", real=True) for i, sym in enumerate(hoist.defs.values())}
    allrep = {**rep, **qrep}

    def fin(items):
        return [(n, e.xreplace(allrep)) for n, e in items]

    nq = len(hoist.defs)
    hoist_lines = [f"    q[{i}] = {printer.doprint(e.xreplace(rep))};"
                   for i, e in enumerate(hoist.defs)]
    stage0_lines = _cse_lines(fin(stage0), printer, "0")
    stage_lines = _cse_lines(fin(stage), printer, "s")
    hit_lines = _cse_lines(fin(sampler_in), printer, "h")

    # Sampled blocks.
    ns = len(system.sampled)
    fields, init, update, update_x = [], [], [], []
    if twins and ns:
        ctx = _NativeTwinHost(where, system)
        ctx_x = _NativeTwinHost(where, system, lane="[l]")
        for i, info in enumerate(system.sampled):
            twin = SAMPLED_TWINS[type(info.block).__name__]
            # no invariant checks: this state is never read from outside
            f, ini, upd, _checks = twin(ctx, i, info)
            fields += f
            init += ini
            update += [f"    case {i}:", *upd, "        break;"]
            update_x += [f"    case {i}:", *twin(ctx_x, i, info)[2], "        break;"]
    # Which earlier samplers' held outputs each sampler's inputs depend on (bit masks).
    held_owner = {sym: i for i, s in enumerate(system.sampled)
                  for syms in s.outputs.values() for sym in syms}
    deps = []
    for s in system.sampled:
        mask = 0
        for syms in s.inputs.values():
            for sym in syms:
                free = expanded[sym].free_symbols if sym in expanded else {sym}
                for f_ in free:
                    if f_ in held_owner:
                        mask |= 1 << held_owner[f_]
        deps.append(mask if ns <= 63 else (1 << 63) - 1)

    L: list[str] = [
        "/* Generated by cpgblocks.native from the fused system; do not edit. */",
        "#include <math.h>",
        "#include <stdint.h>",
        "#include <stdbool.h>",
        "#include <string.h>",
        '#include "sampled.h"',
        "",
        f"#define NX {nx}", f"#define NP {np_}", f"#define NQ {nq}", f"#define NE {ne}",
        f"#define NH {nh}", f"#define NSIG {nsig}", f"#define NG {ng}", f"#define NS {ns}",
        f"#define NALL {nx + nsig + ne + nh}",
        "#define A1(n) ((n) > 0 ? (n) : 1)",
        "#define EXPORT __attribute__((visibility(\"default\")))",
        "",
        *_HELPERS,
        "typedef struct {",
        *("    " + f for f in (fields or ["double unused;"])),
        "} DiscreteState;",
        "typedef struct { DiscreteState d; } Mem;",
        "",
        f"static const uint64_t DEPS[A1(NS)] = {{{', '.join(f'{d}ULL' for d in deps) or '0'}}};",
        "",
        "static void hoist(const double *p, double *q) {",
        "    (void)p; (void)q;",
        *hoist_lines,
        "}",
        "",
        "/* Signals, derivatives and guards at one point (the first stage of a step). */",
        "static void stage0(const double *x, const double *p, const double *q, const double *e,",
        "                   const double *h, double t, double *sig, double *dx, int *g) {",
        "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t; (void)sig; (void)dx;",
        "    (void)g;",
        *stage0_lines,
        "}",
        "",
        "/* Derivatives only (the later stages); inlined: a call per stage costs ~10 % of a",
        " * model-1 step. */",
        "static inline void stage(const double *x, const double *p, const double *q,",
        "                         const double *e, const double *h, double t, double *dx) {",
        "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t; (void)dx;",
        *stage_lines,
        "}",
        "",
        "/* The signals the sampled blocks read (a sample hit's evaluation). */",
        "static void sampler_inputs(const double *x, const double *p, const double *q,",
        "                           const double *e, const double *h, double t, double *sig) {",
        "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t; (void)sig;",
        *hit_lines,
        "}",
        "",
        "static void twin_init(Mem *m, const double *p, double *h) {",
        "    (void)m; (void)p; (void)h;",
        *init,
        "}",
        "",
        "static void twin_update(int i, Mem *m, const double *x, const double *p,",
        "                        const double *e, double *h, const double *sig) {",
        "    (void)m; (void)x; (void)p; (void)e; (void)h; (void)sig;",
        "    switch (i) {",
        *update,
        "    default:",
        "        break;",
        "    }",
        "}",
        "",
    ]
    L += _RUNTIME[0] + _hits(lanes=False) + _RUNTIME[1]
    for method in METHODS:
        L += _run_method(method)
    # The batch kernels (two members in lockstep, SIMD lanes): about two thirds of the compile
    # time, left out of the library of single runs (built with CPG_SINGLE).
    L += ["#ifndef CPG_SINGLE"]
    L += lane_functions(stage0_lines, stage_lines, hit_lines, update_x) + LANE_RUNTIME
    L += _hits(lanes=True)
    for method in METHODS:
        L += _run_method(method, lanes=2) + lane_run(method, *TABLEAUX[method])
    L += ["#endif", ""] + _DISPATCH
    return NativeSource("\n".join(L) + "\n", twins and ns > 0, ns)


_HELPERS = ['#include "cpg_math.h"', "#define fmax cpg_max", "#define fmin cpg_min", ""]


_RUNTIME = r"""
typedef struct {
    const double *E; const long *e_off; const long *e_ts; const long *e_bs;
} Inputs;

static inline void load_e(const Inputs *in, long idx, int b, double *e) {
    for (int i = 0; i < NE; i++)
        e[i] = in->E[in->e_off[i] + idx * in->e_ts[i] + (long)b * in->e_bs[i]];
}

""".splitlines(), r"""
static inline void record(double *REC, long T, int nb, int b, long row, int nrec,
                          const int *rec_idx, const double *x, const double *sig,
                          const double *e, const double *h) {
    double all[A1(NALL)];
    memcpy(all, x, sizeof(double) * NX);
    if (NSIG) memcpy(all + NX, sig, sizeof(double) * NSIG);
    if (NE) memcpy(all + NX + NSIG, e, sizeof(double) * NE);
    if (NH) memcpy(all + NX + NSIG + NE, h, sizeof(double) * NH);
    for (int r = 0; r < nrec; r++) REC[((long)r * T + row) * nb + b] = all[rec_idx[r]];
}

static inline int finite_all(const double *x) {
    double z = 0.0;
    for (int i = 0; i < NX; i++) z += x[i] * 0.0;
    return z == z;
}

typedef struct {
    int nb; long k0; long k1; long n_total; double dt;
    double *X; const double *P; double *H; Mem *M;
    Inputs in;
    const long *periods;
    double *REC; long T; int nrec; const int *rec_idx; int rec_every;
    long long *G; long *bad;
} Run;

/* After the last step: the hits at n_total, then the last row. */
static void finish(const Run *r, int b, double *x, const double *p, const double *q,
                   double *h, Mem *m) {
    double sig[A1(NSIG)], e[A1(NE)], dx[A1(NX)];
    int g[A1(NG)];
    long k = r->n_total;
    hits(k, r->dt, r->periods, m, x, p, q, &r->in, b, h, sig);
    if (k % r->rec_every == 0 && r->nrec) {
        load_e(&r->in, 2 * k, b, e);
        stage0(x, p, q, e, h, k * r->dt, sig, dx, g);
        record(r->REC, r->T, r->nb, b, k / r->rec_every, r->nrec, r->rec_idx, x, sig, e, h);
    }
}
""".splitlines()


def _hits(lanes: bool) -> list[str]:
    """``hits`` (member ``b``) or, with ``lanes``, ``hits_x`` (the ``LANES`` members ``b[]``):
    the sample hits at step k (twins in C), in diagram order; the sampled blocks' inputs are
    evaluated again only when a sampler depends on a held output updated since the last
    evaluation."""
    if lanes:
        name, x, a, arr, cast = "hits_x", "_x", "(*{})[LANES]", "[A1({})][LANES]", \
            "(const double (*)[LANES])"
        mem, member, update = "Mem *const *m", "const int *b", \
            "for (int l = 0; l < LANES; l++) twin_update_x(i, m[l], l, x, p, cst e, h, cst sig);"
    else:
        name, x, a, arr, cast = "hits", "", "*{}", "[A1({})]", ""
        mem, member, update = "Mem *m", "int b", "twin_update(i, m, x, p, e, h, sig);"
    update = update.replace("cst ", cast)
    return [f"static void {name}(long k, double dt, const long *periods, {mem},",
            f"    const double {a.format('x')}, const double {a.format('p')}, "
            f"const double {a.format('q')},",
            f"    const Inputs *in, {member}, double {a.format('h')}, double {a.format('sig')}) {{",
            "    if (NS == 0 || periods == 0) return;",
            f"    double e{arr.format('NE')};",
            "    int fresh = 0;",
            "    uint64_t changed = 0;",
            "    for (int i = 0; i < NS; i++) {",
            "        if (k % periods[i]) continue;",
            "        if (!fresh || (DEPS[i] & changed)) {",
            f"            load_e{x}(in, 2 * k, b, e);",
            f"            sampler_inputs{x}(x, p, q, {cast}e, {cast}h, k * dt, sig);",
            "            fresh = 1;",
            "            changed = 0;",
            "        }",
            f"        {update}",
            "        changed |= (i < 63) ? (1ULL << i) : ~0ULL;",
            "    }",
            "}", ""]


def _run_method(method: str, lanes: int = 1) -> list[str]:
    """``run_METHOD(r, b)``: steps k0..k1-1 of member b; with ``lanes`` = 2,
    ``run_METHOD_x2(r, b_a, b_b)`` runs two members in lockstep, so the CPU overlaps their
    (latency-bound) stages. The arithmetic per member is the same, so are the results. A pair
    stops at the first non-finite member; the other goes on alone."""
    stages, weights = TABLEAUX[method]
    ns = len(stages)
    sfx = [""] if lanes == 1 else ["_a", "_b"]

    def each(fmt: str) -> list[str]:
        return [fmt.format(s=x) for x in sfx]

    name = f"run_{method}" if lanes == 1 else f"run_{method}_x{lanes}"
    L = [f"static void {name}(const Run *r, {', '.join(f'int b{x}' for x in sfx)}) {{",
         *each("    double *X{s} = r->X + (long)b{s} * NX;"),
         *each("    const double *p{s} = r->P + (long)b{s} * NP;"),
         *each("    double *h{s} = r->H + (long)b{s} * NH;"),
         *each("    Mem *m{s} = r->M + b{s};"),
         "    const double dt = r->dt;",
         *each("    double q{s}[A1(NQ)], sig{s}[A1(NSIG)], e{s}[A1(NE)], xs{s}[A1(NX)];"),
         *each(f"    double d{{s}}[{ns}][A1(NX)];"),
         *each("    int g{s}[A1(NG)];"),
         "    long long gc[A1(NG)];",
         *each("    (void)xs{s};"),
         "    for (int j = 0; j < NG; j++) gc[j] = 0;",
         *each("    hoist(p{s}, q{s});")]
    L += c_step_weights(method)
    L += ["    long k;",
          "    for (k = r->k0; k < r->k1; k++) {",
          *each("        hits(k, dt, r->periods, m{s}, X{s}, p{s}, q{s}, &r->in, b{s}, h{s}, "
                "sig{s});")]
    last_j = None
    for si, (c, incs) in enumerate(stages):
        j = int(round(2 * c))
        if j != last_j:
            L += each(f"        load_e(&r->in, 2 * k + {j}, b{{s}}, e{{s}});")
            last_j = j
        if si == 0:
            L += [*each("        stage0(X{s}, p{s}, q{s}, e{s}, h{s}, k * dt, sig{s}, d{s}[0], "
                        "g{s});"),
                  *each("        for (int j = 0; j < NG; j++) gc[j] += g{s}[j] != 0;"),
                  "        if (r->nrec && k % r->rec_every == 0) {",
                  *each("            record(r->REC, r->T, r->nb, b{s}, k / r->rec_every, "
                        "r->nrec, r->rec_idx, X{s}, sig{s}, e{s}, h{s});"),
                  "        }"]
        else:
            inc = " + ".join(f"w{st}_{si} * d{{s}}[{st}][i]" for st, w in incs)
            L += [*each(f"        for (int i = 0; i < NX; i++) xs{{s}}[i] = X{{s}}[i] + {inc};"),
                  *each(f"        stage(xs{{s}}, p{{s}}, q{{s}}, e{{s}}, h{{s}}, (k + {c!r}) * dt, "
                        f"d{{s}}[{si}]);")]
    acc = " + ".join(f"b{st} * d{{s}}[{st}][i]" for st in range(len(weights)))
    L += each(f"        for (int i = 0; i < NX; i++) X{{s}}[i] = X{{s}}[i] + {acc};")
    if lanes == 1:
        L += ["        if (!finite_all(X)) { r->bad[b] = k + 1; k++; break; }",
              "    }",
              "    for (int j = 0; j < NG; j++) r->G[j] += gc[j];",
              "    if (k == r->n_total && !r->bad[b]) finish(r, b, X, p, q, h, m);",
              "}", ""]
        return L
    L += ["        const int ok_a = finite_all(X_a), ok_b = finite_all(X_b);",
          "        if (!(ok_a && ok_b)) {",
          "            if (!ok_a) r->bad[b_a] = k + 1;",
          "            if (!ok_b) r->bad[b_b] = k + 1;",
          "            k++;",
          "            break;",
          "        }",
          "    }",
          "    for (int j = 0; j < NG; j++) r->G[j] += gc[j];"]
    for x in sfx:
        L += [f"    if (!r->bad[b{x}]) {{",
              "        if (k < r->k1) {",
              "            Run rest = *r;",
              "            rest.k0 = k;",
              f"            run_{method}(&rest, b{x});",
              "        } else if (k == r->n_total) {",
              f"            finish(r, b{x}, X{x}, p{x}, q{x}, h{x}, m{x});",
              "        }",
              "    }"]
    return L + ["}", ""]


_DISPATCH = r"""
EXPORT long cpg_mem_size(void) { return (long)sizeof(Mem); }
EXPORT int cpg_sizes(int *out) {
    out[0] = NX; out[1] = NP; out[2] = NE; out[3] = NH; out[4] = NSIG; out[5] = NG;
    out[6] = NS; out[7] = NQ;
    return 8;
}
#ifdef CPG_SINGLE
EXPORT int cpg_lanes(void) { return 1; }
#else
EXPORT int cpg_lanes(void) { return LANES; }
#endif

EXPORT void cpg_init(int nb, const double *P, double *H, Mem *M) {
    for (int b = 0; b < nb; b++) twin_init(M + b, P + (long)b * NP, H + (long)b * NH);
}

/* Steps k0..k1-1 of every member; at k1 == n_total also the final hits and row. Returns the
 * number of members that became non-finite (bad[b] = step + 1). */
EXPORT int cpg_run(int method, int nb, long k0, long k1, long n_total, double dt,
                   double *X, const double *P, double *H, Mem *M,
                   const double *E, const long *e_off, const long *e_ts, const long *e_bs,
                   const long *periods,
                   double *REC, long T, int nrec, const int *rec_idx, int rec_every,
                   long long *G, long *bad) {
    Run r = {nb, k0, k1, n_total, dt, X, P, H, M, {E, e_off, e_ts, e_bs}, periods,
             REC, T, nrec, rec_idx, rec_every, G, bad};
    int nbad = 0;
    int b = 0;
    while (b < nb) {  /* LANES members at a time (run_*_x), then two by two (run_*_x2) */
        if (bad[b]) { b++; continue; }
#ifndef CPG_SINGLE
        int c, group[LANES], n = 0;
        for (c = b; c < nb && n < LANES; c++)
            if (!bad[c]) group[n++] = c;
        if (n == LANES) {
            switch (method) {
            case 0: run_rk4_x(&r, group); break;
            case 1: run_heun_x(&r, group); break;
            default: run_euler_x(&r, group); break;
            }
            for (int l = 0; l < LANES; l++) nbad += bad[group[l]] != 0;
            b = c;
            continue;
        }
        for (c = b + 1; c < nb && bad[c]; c++) {}
        if (c < nb) {
            switch (method) {
            case 0: run_rk4_x2(&r, b, c); break;
            case 1: run_heun_x2(&r, b, c); break;
            default: run_euler_x2(&r, b, c); break;
            }
            nbad += (bad[b] != 0) + (bad[c] != 0);
            b = c + 1;
            continue;
        }
#endif
        switch (method) {
        case 0: run_rk4(&r, b); break;
        case 1: run_heun(&r, b); break;
        default: run_euler(&r, b); break;
        }
        nbad += bad[b] != 0;
        b++;
    }
    return nbad;
}

/* Every signal of every member at step k (for sampled blocks run from Python). */
EXPORT void cpg_evaluate(int nb, long k, double dt, const double *X, const double *P,
                         const double *H, const double *E, const long *e_off,
                         const long *e_ts, const long *e_bs, double *SIG) {
    Inputs in = {E, e_off, e_ts, e_bs};
    double q[A1(NQ)], e[A1(NE)], dx[A1(NX)];
    int g[A1(NG)];
    for (int b = 0; b < nb; b++) {
        const double *p = P + (long)b * NP;
        hoist(p, q);
        load_e(&in, 2 * k, b, e);
        stage0(X + (long)b * NX, p, q, e, H + (long)b * NH, k * dt, SIG + (long)b * A1(NSIG),
               dx, g);
    }
}
""".splitlines()
