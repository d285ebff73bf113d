"""C source of the native simulation loop, generated from a :class:`FusedSystem`.

The expressions are those of the Python path (:mod:`cpgblocks.python_backend.codegen`): every
signal, derivative and guard fully expanded, parameter-only subexpressions hoisted out of the loop
(:class:`~cpgblocks.lowering.hoisting.ParameterHoist`) and common subexpressions eliminated
(``sympy.cse``). They are emitted by the C emitter the FMUs use
(:mod:`cpgblocks.lowering.c_emitter`, in :data:`NATIVE_STYLE`), and declared sampled blocks run
the C generated from their declarations as in the FMUs (:mod:`cpgblocks.lowering.discrete_c`).

Layout, per batch member: ``x[NX]`` states, ``p[NP]`` parameters, ``q[NQ]`` hoisted invariants,
``e[NE]`` external inputs (loaded per stage from the half-step grid), ``h[NH]`` held outputs of
sampled blocks, ``sig[NSIG]`` signals and the sampled blocks' discrete state ``m->d``.

Only the model's functions, the integrators' steps (from their tableaux) and the switches over
the method table are generated; the loop's fixed C is included from ``fmus/native/``
(``loop.h``, ``lanes.h``, ``dispatch.h``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import sympy as sp

from cpgblocks import lowering, native
from cpgblocks.core import functions
from cpgblocks.core.compile import FusedSystem
from cpgblocks.core.errors import SimulationError
from cpgblocks.core.run import METHODS
from cpgblocks.lowering.c_emitter import Assign, Style, emit_body, invariants, parameter_hoist
from cpgblocks.lowering.c_printer import CPrinter, c_lines, lane_lines
from cpgblocks.lowering.digest import generator_digest, structure_lines
from cpgblocks.lowering.discrete_c import DiscreteHost, discrete_c
from cpgblocks.lowering.hoisting import substitute
from cpgblocks.lowering.integrators import TABLEAUX, c_step_weights
from cpgblocks.lowering.statements import Item
from cpgblocks.native.lanes import lane_functions, lane_run

#: C integer code of each method in ``cpg_run``.
METHOD_CODE = {m: i for i, m in enumerate(METHODS)}


def method_switch(name: str, params: str, args: str, suffix: str = "") -> list[str]:
    """``NAME(method, r, PARAMS)``: the step function ``run_METHOD{suffix}`` of each method's
    code in :data:`METHOD_CODE` (``cpg_run``'s dispatch, ``fmus/native/dispatch.h``)."""
    cases = [f"    case {code}: run_{m}{suffix}({args}); break;" for m, code in METHOD_CODE.items()]
    return [f"static void {name}(int method, const Run *r, {params}) {{", "    switch (method) {",
            *cases, "    default: break;", "    }", "}", ""]


def source_key(system: FusedSystem, in_c: bool) -> str:
    """What :func:`generate_c` reads, as a digest: the fused system and the generator."""
    # this package and the lowering layer: a new generator module is covered without a list
    parts = [generator_digest(native, lowering, functions), f"in_c={in_c}"]
    parts += structure_lines(system)
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


@dataclass
class NativeSource:
    """Generated C text and what the Python side needs to drive it."""

    text: str
    in_c: bool  # sampled blocks run in C (from their declarations); else from Python between hits
    n_sampled: int


#: The native stage functions' bodies in the shared C emitter: expanded expressions over C
#: locations, one CSE per block, every exp from the vector exp the SIMD lanes use.
NATIVE_STYLE = Style(cse_per_statement=False, at_level=False, named_exps=True,
                     exp_call="cpg_exp_v")


def _stage_items(finals: list[tuple[str, sp.Expr]], tag: str) -> list[Item]:
    """The body computing ``finals``: their exps batched in waves of ``cpg_exp_v`` (as the FMUs'
    of ``cpg_exp_n``), then the expressions themselves, common subexpressions eliminated
    within each block (:func:`~cpgblocks.lowering.c_emitter.emit_body`)."""
    return emit_body([Assign(n, e) for n, e in finals], NATIVE_STYLE, tag).items


def _locations(system: FusedSystem) -> tuple[dict[sp.Symbol, str], dict[sp.Symbol, sp.Symbol]]:
    """Where each symbol lives in the native layout (``where``, the sampled blocks' C reads
    it), and the C-named symbols the stage expressions are written over (``rep``)."""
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
    return where, rep


@dataclass
class _Bodies:
    """The generated functions' bodies: the hoisted invariants and the items of
    ``stage0``, ``stage`` and ``sampler_inputs``."""

    hoisted: list[Item]
    stage0: list[Item]
    stage: list[Item]
    hit: list[Item]


def _bodies(system: FusedSystem, rep: dict[sp.Symbol, sp.Symbol]) -> _Bodies:
    derivs, expanded = system.expanded
    hoist = parameter_hoist(system.params)

    def prep(e):
        return hoist(sp.sympify(e))

    stage0 = ([(f"sig[{j}]", prep(expanded[s.symbol])) for j, s in enumerate(system.signals)]
              + [(f"dx[{i}]", prep(d)) for i, d in enumerate(derivs)]
              + [(f"g[{k}]", prep(substitute(g, expanded))) for k, (_, g) in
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
        return [(n, substitute(e, allrep)) for n, e in items]

    return _Bodies(invariants(hoist, "q", rep), _stage_items(fin(stage0), "0"),
                   _stage_items(fin(stage), "s"), _stage_items(fin(sampler_in), "h"))


@dataclass
class _SampledC:
    """The sampled blocks' C in the native layout: ``DiscreteState`` fields, init lines, the
    cases of ``discrete_update`` and of its lane form ``discrete_update_x``."""

    fields: list[str]
    init: list[str]
    update: list[str]
    update_x: list[str]


def _sampled_c(system: FusedSystem, where: dict[sp.Symbol, str], in_c: bool) -> _SampledC:
    out = _SampledC([], [], [], [])
    if not (in_c and system.sampled):
        return out
    host = DiscreteHost(where, {p.name: where[p.symbol] for p in system.params},
                        SimulationError, "native")
    host_x = replace(host, lane="[l]")  # the lane arrays of discrete_update_x
    for i, info in enumerate(system.sampled):
        # no invariant checks: this state is never read from outside
        code = discrete_c(host, i, info)
        out.fields += code.fields
        out.init += code.init
        out.update += [f"    case {i}:", *code.update, "        break;"]
        out.update_x += [f"    case {i}:", *discrete_c(host_x, i, info).update, "        break;"]
    return out


def _held_deps(system: FusedSystem) -> list[int]:
    """Which earlier samplers' held outputs each sampler's inputs depend on (bit masks)."""
    expanded = system.expanded[1]
    ns = len(system.sampled)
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
    return deps


def _sizes(system: FusedSystem, nq: int) -> list[str]:
    """The ``#define``s of the layout's sizes."""
    nx, np_, ne = len(system.states), len(system.params), len(system.inputs)
    nh, nsig, ng = len(system.held), len(system.signals), len(system.guards)
    ns = len(system.sampled)
    return [f"#define NX {nx}", f"#define NP {np_}", f"#define NQ {nq}", f"#define NE {ne}",
            f"#define NH {nh}", f"#define NSIG {nsig}", f"#define NG {ng}", f"#define NS {ns}",
            f"#define NALL {nx + nsig + ne + nh}"]


def generate_c(system: FusedSystem, in_c: bool = True) -> NativeSource:
    """The C translation unit for ``system`` (see the module docstring)."""
    printer = CPrinter()
    where, rep = _locations(system)
    bodies = _bodies(system, rep)
    sampled = _sampled_c(system, where, in_c)
    deps = _held_deps(system)
    L = _preamble(system, len(bodies.hoisted), sampled.fields, deps)
    L += _model_functions(bodies, sampled, printer)
    L += ['#include "loop.h"', ""]
    for method in METHODS:
        L += _run_method(method)
    L += method_switch("run_method", "int b", "r, b")
    # The batch kernels (two members in lockstep, SIMD lanes): about two thirds of the compile
    # time, left out of the library of single runs (built with CPG_SINGLE).
    L += ["#ifndef CPG_SINGLE", '#include "lanes.h"', ""]
    L += lane_functions(lane_lines(bodies.stage0), lane_lines(bodies.stage),
                        lane_lines(bodies.hit), sampled.update_x)
    for method in METHODS:
        L += _run_method(method, lanes=2) + lane_run(method, *TABLEAUX[method],
                                                     c_step_weights(method))
    L += method_switch("run_method_x2", "int b_a, int b_b", "r, b_a, b_b", "_x2")
    L += method_switch("run_method_x", "const int *b", "r, b", "_x")
    L += ["#endif", "", '#include "dispatch.h"']
    ns = len(system.sampled)
    return NativeSource("\n".join(L) + "\n", in_c and ns > 0, ns)


def _preamble(system: FusedSystem, nq: int, fields: list[str], deps: list[int]) -> list[str]:
    """Includes, sizes, helpers, the discrete state's struct and the samplers' dependencies."""
    return [
        "/* Generated by cpgblocks.native from the fused system; do not edit. */",
        "#include <math.h>",
        "#include <stdint.h>",
        "#include <stdbool.h>",
        "#include <string.h>",
        '#include "sampled.h"',
        "",
        *_sizes(system, nq),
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
    ]


def _model_functions(bodies: _Bodies, sampled: _SampledC, printer: CPrinter) -> list[str]:
    """``hoist``, the stage functions, ``sampler_inputs`` and the sampled blocks' functions."""
    return [
        "static void hoist(const double *p, double *q) {",
        "    (void)p; (void)q;",
        *c_lines(bodies.hoisted, printer, NATIVE_STYLE.exp_call),
        "}",
        "",
        "/* Signals, derivatives and guards at one point (the first stage of a step). */",
        "static void stage0(const double *x, const double *p, const double *q, const double *e,",
        "                   const double *h, double t, double *sig, double *dx, int *g) {",
        "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t; (void)sig; (void)dx;",
        "    (void)g;",
        *c_lines(bodies.stage0, printer, NATIVE_STYLE.exp_call),
        "}",
        "",
        "/* Derivatives only (the later stages), inlined into the step loop. */",
        "static inline void stage(const double *x, const double *p, const double *q,",
        "                         const double *e, const double *h, double t, double *dx) {",
        "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t; (void)dx;",
        *c_lines(bodies.stage, printer, NATIVE_STYLE.exp_call),
        "}",
        "",
        "/* The signals the sampled blocks read (a sample hit's evaluation). */",
        "static void sampler_inputs(const double *x, const double *p, const double *q,",
        "                           const double *e, const double *h, double t, double *sig) {",
        "    (void)x; (void)p; (void)q; (void)e; (void)h; (void)t; (void)sig;",
        *c_lines(bodies.hit, printer, NATIVE_STYLE.exp_call),
        "}",
        "",
        "static void discrete_init(Mem *m, const double *p, double *h) {",
        "    (void)m; (void)p; (void)h;",
        *sampled.init,
        "}",
        "",
        "static void discrete_update(int i, Mem *m, const double *x, const double *p,",
        "                        const double *e, double *h, const double *sig) {",
        "    (void)m; (void)x; (void)p; (void)e; (void)h; (void)sig;",
        "    switch (i) {",
        *sampled.update,
        "    default:",
        "        break;",
        "    }",
        "}",
        "",
    ]


_HELPERS = ['#include "cpg_math.h"', "#define fmax cpg_max", "#define fmin cpg_min", ""]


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
         "    long long gc[A1(NG)], gf[A1(NG)];  /* counts, first step + 1 */",
         *each("    (void)xs{s};"),
         "    for (int j = 0; j < NG; j++) gc[j] = gf[j] = 0;",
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
                  # one pass: the counts start at 0, so a guard's first step is the first
                  # on which it engages (a second loop testing the counts cost ~1 % a step)
                  "        for (int j = 0; j < NG; j++) {",
                  "            const int on = " + " + ".join(f"(g{x}[j] != 0)" for x in sfx)
                  + ";",
                  "            gf[j] = (gf[j] || !on) ? gf[j] : k + 1;",
                  "            gc[j] += on;",
                  "        }",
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
    return L + _run_end(method, sfx)


def _run_end(method: str, sfx: list[str]) -> list[str]:
    """The end of ``run_METHOD`` (``sfx`` = ``[""]``) or of its pair's step loop: a member gone
    non-finite stops it, the guards' counts are added and a member at the end is finished; in a
    pair, a member that can go on does so alone."""
    if sfx == [""]:
        return ["        if (!finite_all(X)) { r->bad[b] = k + 1; k++; break; }",
                "    }",
                "    add_guards(r, gc, gf);",
                "    if (k == r->n_total && !r->bad[b]) finish(r, b, X, p, q, h, m);",
                "}", ""]
    L = ["        const int ok_a = finite_all(X_a), ok_b = finite_all(X_b);",
         "        if (!(ok_a && ok_b)) {",
         "            if (!ok_a) r->bad[b_a] = k + 1;",
         "            if (!ok_b) r->bad[b_b] = k + 1;",
         "            k++;",
         "            break;",
         "        }",
         "    }",
         "    add_guards(r, gc, gf);"]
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
