"""The arithmetic of every dataflow unit: statements = rounded sums of products.

Each dataflow unit (pose, velocity, acceleration, force, torque, end effector) is described once,
symbolically, as an ordered list of statements

    dst = sat( round( sum_k (a_k * b_k) << shl_k , shift ) )       (format of dst)

where a_k, b_k are unit registers (inputs, carried state, earlier results) or constants from the
robot. `UnitBuilder` quantises the constants, folds known ones (the base link's zero velocity,
identity pose ...) and drops exact zeros, giving one *program* per link. The bit-accurate model
runs the programs here (`execute`); the RTL (hw/engine.py) schedules the very same programs
onto its multiply-accumulate lanes as microcode. So a mismatch between RTL and model is a
hardware bug (schedule, hazard, datapath), and an error of the model against the float golden is
a numerics or equation bug, never a drift between two hand-written copies.

Term kinds (what the RTL multiplier sees):
  "vv": register * register           product binary point fa + fb
  "vc": register * immediate           immediate at binary point fc, chosen as fine as fits
  "c" : immediate * 1                  a constant bias term
Products are exact (64-bit), shifted left by shl_k to the statement's common binary point S,
summed exactly, rounded half up once to dst's format, then saturated (flag).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from golden.fixed.formats import CONST_GUARD, IMM_MAX, WORD_MAX, WORD_MIN, QFormat


@dataclass(frozen=True)
class Term:
    kind: str            # "vv", "vc" or "c"
    a: str | None        # register operand (None for "c")
    b: str | None        # second register operand ("vv" only)
    imm: int             # immediate word ("vc", "c")
    shl: int             # left shift of the product to the statement's binary point
    neg: bool = False    # subtract the product ("vv" only; constants carry their own sign)


@dataclass(frozen=True)
class Stmt:
    dst: str
    fmt: QFormat
    terms: tuple         # of Term; an empty sum is written as one "c" term with imm 0
    shift: int           # rounding right shift from the product point to dst's point


@dataclass
class Program:
    """One link's program of one unit."""
    stmts: list
    known: dict          # symbols folded to constants for this link (not in registers)

    @property
    def macs(self) -> int:
        return sum(len(s.terms) for s in self.stmts)


def const_frac(c: float, limit: int) -> int:
    """Finest binary point (<= limit) at which the constant c still fits an immediate."""
    f = limit
    while f > -64 and abs(round(c * 2.0 ** f)) > IMM_MAX:
        f -= 1
    return f


class UnitBuilder:
    """Builds one link's program of one unit from symbolic statements.

    inputs: {symbol: QFormat} of the unit's registers available at the start (stream inputs and
    carried state); known: {symbol: float} symbols whose value is a known constant for this link
    (folded away, e.g. the previous link's velocity for the base link); aliases: {symbol:
    ((coef, register or None), ...)} symbols that are exactly a signed sum of registers (coef
    +-1) and constants (register None), expanded in every product (e.g. an entry of an
    axis-aligned joint's relative rotation is 0, +-1, +-sin q or +-cos q: no register, no
    multiply to compute it, and no multiply by a zero entry).
    """

    def __init__(self, inputs: dict, known: dict | None = None, aliases: dict | None = None):
        self.fmt = dict(inputs)
        self.known = dict(known or {})
        self.aliases = dict(aliases or {})
        for x, parts in self.aliases.items():
            bad = [c for c, r in parts if r is not None and abs(c) != 1.0]
            if bad:
                raise ValueError(f"alias {x!r}: register coefficients must be +-1, got {bad}")
        self.stmts: list[Stmt] = []

    def _expand(self, products):
        """Products with aliased factors -> products of registers and constants."""
        out = []
        for pr in products:
            x, y = pr[0], pr[1]
            sign = pr[2] if len(pr) > 2 else 1
            if isinstance(x, str) and x in self.aliases:
                out += self._expand([(r if r is not None else c, y, sign * (c if r else 1))
                                     for c, r in self.aliases[x]])
            elif isinstance(y, str) and y in self.aliases:
                out += self._expand([(x, r if r is not None else c, sign * (c if r else 1))
                                     for c, r in self.aliases[y]])
            else:
                out.append((x, y, sign))
        return out

    def _value(self, x):
        """-> ('v', symbol) or ('c', float)."""
        if isinstance(x, str):
            if x in self.known:
                return ("c", float(self.known[x]))
            if x not in self.fmt:
                raise KeyError(f"unknown symbol {x!r}")
            return ("v", x)
        return ("c", float(x))

    def stmt(self, dst: str, fmt: QFormat, products):
        """dst = sum of sign * x * y over `products` [(x, y) or (x, y, sign), ...]; x, y are
        symbols or float constants, sign +1 or -1."""
        raw = []
        for pr in self._expand(products):
            x, y = pr[0], pr[1]
            sign = pr[2] if len(pr) > 2 else 1
            (kx, vx), (ky, vy) = self._value(x), self._value(y)
            if kx == "v" and ky == "v":
                raw.append(("vv", vx, vy, sign, self.fmt[vx].frac + self.fmt[vy].frac))
                continue
            if kx == "c" and ky == "c":
                c = vx * vy * sign
                if c == 0.0:
                    continue
                fc = const_frac(c, fmt.frac + CONST_GUARD)
                imm = int(round(c * 2.0 ** fc))
                if imm:
                    raw.append(("c", None, None, imm, fc))
                continue
            var, c = (vx, vy) if kx == "v" else (vy, vx)
            c *= sign
            if c == 0.0:
                continue
            fv = self.fmt[var].frac
            fc = const_frac(c, fmt.frac + CONST_GUARD - fv)
            imm = int(round(c * 2.0 ** fc))
            if imm:
                raw.append(("vc", var, None, imm, fv + fc))
        if not raw:
            self.known[dst] = 0.0           # folded: later statements drop it
            self.stmts.append(Stmt(dst, fmt, (Term("c", None, None, 0, 0),), 0))
            self.fmt[dst] = fmt
            return
        S = max(max(r[4] for r in raw), fmt.frac)
        terms = tuple(Term(k, a, b, 0, S - s, neg=(imm == -1)) if k == "vv" else
                      Term(k, a, b, imm, S - s) for k, a, b, imm, s in raw)
        self.stmts.append(Stmt(dst, fmt, terms, S - fmt.frac))
        self.fmt[dst] = fmt
        self.known.pop(dst, None)

    def program(self, needed) -> Program:
        """Dead-code elimination: keep only statements that `needed` symbols depend on."""
        need = set(needed)
        keep = []
        for s in reversed(self.stmts):
            if s.dst in need:
                keep.append(s)
                need.discard(s.dst)
                for t in s.terms:
                    need.update(x for x in (t.a, t.b) if x is not None)
        return Program(stmts=list(reversed(keep)), known={k: v for k, v in self.known.items()})


def cross(a, b):
    """(a x b) as three lists of products (x, y, sign); a, b are 3-lists of symbols/constants."""
    return [[(a[1], b[2], 1), (a[2], b[1], -1)],
            [(a[2], b[0], 1), (a[0], b[2], -1)],
            [(a[0], b[1], 1), (a[1], b[0], -1)]]


def _to_obj(x):
    return np.asarray(x).astype(object)


def execute(program: Program, regs: dict, batch: int):
    """Run one link's program on integer registers (B,) -> (regs updated, saturated (B,) bool).

    Exact integer arithmetic (Python ints in object arrays), as the RTL's wide accumulator."""
    sat = np.zeros(batch, dtype=bool)
    for s in program.stmts:
        acc = np.zeros(batch, dtype=object)
        for t in s.terms:
            if t.kind == "vv":
                p = _to_obj(regs[t.a]) * _to_obj(regs[t.b])
                if t.neg:
                    p = -p
            elif t.kind == "vc":
                p = _to_obj(regs[t.a]) * t.imm
            else:
                p = np.full(batch, t.imm, dtype=object)
            acc = acc + (p * (1 << t.shl) if t.shl else p)
        if s.shift:
            acc = (acc + (1 << (s.shift - 1))) >> s.shift
        hi, lo = acc > WORD_MAX, acc < WORD_MIN
        sat |= (hi | lo).astype(bool)
        acc = np.where(hi, WORD_MAX, np.where(lo, WORD_MIN, acc))
        regs[s.dst] = acc.astype(np.int64)
    return regs, sat


@dataclass
class UnitSpec:
    """A dataflow unit: register inputs from its stream, carried state, outputs, and one
    Program per link (index = link number in the order the unit sees links)."""
    name: str
    inputs: dict                 # {symbol: QFormat} written from the input stream
    outputs: dict                # {symbol: QFormat} sent on the output stream
    carry: dict                  # {state symbol: result symbol of the previous link} (the RTL
                                 # keeps these in two register banks, hw.engine.schedule)
    carry_fmt: dict              # {state symbol: QFormat}
    programs: list               # Program per link
    link_order: list = field(default_factory=list)   # robot link index of each program

    def run(self, inputs_per_link, batch):
        """Model of the unit over all links: list of {input symbol: (B,) ints} in program order
        -> (list of {output symbol: (B,) ints}, saturated (B,) bool)."""
        state, outs = {}, []
        sat = np.zeros(batch, dtype=bool)
        for k, prog in enumerate(self.programs):
            regs = dict(inputs_per_link[k])
            if k > 0:
                regs.update(state)
            regs, s = execute(prog, regs, batch)
            sat |= s
            outs.append({o: regs[o] for o in self.outputs})
            state = {c: regs[src] for c, src in self.carry.items() if src in regs}
        return outs, sat
