"""The arithmetic of every dataflow unit: statements = rounded sums of products.

Each dataflow unit (pose, velocity, acceleration, force, torque, end effector) is described once,
symbolically, as an ordered list of statements

    dst = sat( round( sum_k (a_k * b_k) << shl_k , shift ) )       (format of dst)

where a_k, b_k are unit registers (inputs, carried state, earlier results) or constants from the
robot. `UnitBuilder` quantises the constants, folds known ones (the base link's zero velocity,
identity pose ...) and drops exact zeros, giving one *program* per link. The bit-accurate model
runs the programs here (`execute`); the RTL (hw/datapath/engine.py) schedules the very same programs
onto its multiply-accumulate lanes as microcode. So a mismatch between RTL and model is a
hardware bug (schedule, hazard, datapath), and an error of the model against the float golden is
a numerics or equation bug, never a drift between two hand-written copies.

Term kinds (what the RTL multiplier sees):
  "vv": register * register           product binary point fa + fb
  "vc": register * immediate           immediate at binary point fc, chosen as fine as fits
  "c" : immediate * 1                  a constant bias term
Products are exact, shifted left by shl_k to the statement's common binary point S, summed
exactly, rounded half up once to dst's format, then saturated to dst's width (flag).

A second statement kind, `op="recip"`, is the reciprocal unit (golden.fixed.datapath.reciprocal) in
floating form: dst holds 1/src as a mantissa in [1, 2) (MANT_FRAC fraction bits, bits
0 .. MANT_FRAC) and an exponent (the bits above, signed), `pack_reciprocal`; a pivot src <= 0
is taken as one LSB and raises the PIVOT event. It is read only by a "vr" term, register *
reciprocal, alone in its statement: the product a * mant is rounded by a shift that depends on
the exponent (shift - exp: right, or left when negative), so the reciprocal keeps its relative
precision whatever the pivot's size. The engine schedules reciprocals on a reciprocal lane.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from golden.fixed.datapath import reciprocal as recip
from golden.fixed.datapath.formats import CONST_GUARD, IMM_MAX, QFormat


@dataclass(frozen=True)
class Term:
    """One product of a statement (see the module docstring for the kinds)."""
    kind: str            # "vv", "vc" or "c"
    a: str | None        # register operand (None for "c")
    b: str | None        # second register operand ("vv" only)
    imm: int             # immediate word ("vc", "c")
    shl: int             # left shift of the product to the statement's binary point
    neg: bool = False    # subtract the product ("vv" only; constants carry their own sign)


@dataclass(frozen=True)
class Stmt:
    """dst = sat(round(sum of terms >> shift)) in fmt; or, op "recip", dst = 1 / terms[0].a
    (src_fmt: the operand's format, which the reciprocal unit is built for)."""
    dst: str
    fmt: QFormat
    terms: tuple         # of Term; an empty sum is written as one "c" term with imm 0
    shift: int           # rounding right shift from the product point to dst's point
    op: str = "mac"      # "mac" or "recip"
    src_fmt: QFormat | None = None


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
        self.recips: set = set()            # registers holding a reciprocal (floating form)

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

    def recip(self, dst: str, src: str, lane: QFormat | None = None):
        """dst = 1 / src (the reciprocal unit, floating form: see the module docstring).
        lane: the reciprocal unit's input format when one unit serves operands of several
        formats (default: src's own); src is shifted left onto the lane's binary point, which
        must hold it (as many integer and fraction bits), so the value is unchanged."""
        self._value(src)
        if src in self.known or src in self.aliases:
            raise ValueError(f"reciprocal of {src!r}: the operand must be a register")
        have = self.fmt[src]
        lane = lane or have
        shl = lane.frac - have.frac
        if shl < 0 or lane.width - lane.frac < have.width - have.frac:
            raise ValueError(f"reciprocal of {src!r}: lane format {lane.name} cannot hold "
                             f"{have.name}")
        fmt = reciprocal_format(lane)
        self.stmts.append(Stmt(dst, fmt, (Term("r", src, None, 0, shl),), 0, op="recip",
                               src_fmt=lane))
        self.fmt[dst] = fmt
        self.recips.add(dst)
        self.known.pop(dst, None)

    def _times_reciprocal(self, dst, fmt, products, halve):
        """dst = a * (1/x): the one product of a statement reading a reciprocal register."""
        if len(products) != 1 or halve:
            raise ValueError(f"{dst}: a reciprocal must be the only product of its statement")
        x, y, sign = products[0]
        a, r = (x, y) if isinstance(y, str) and y in self.recips else (y, x)
        if sign != 1 or (isinstance(a, str) and a in self.recips):
            raise ValueError(f"{dst}: a reciprocal multiplies one register or constant, "
                             "positively")
        kind, value = self._value(a)
        if kind == "v":
            term, fa = Term("vr", a, r, 0, 0), self.fmt[a].frac
        else:                               # a constant: an immediate at its finest point
            fa = const_frac(value, fmt.frac + CONST_GUARD)
            term = Term("vr", None, r, int(round(value * 2.0 ** fa)), 0)
        shift = recip.MANT_FRAC + fa - fmt.frac
        self.stmts.append(Stmt(dst, fmt, (term,), shift))
        self.fmt[dst] = fmt
        self.known.pop(dst, None)

    def stmt(self, dst: str, fmt: QFormat, products, halve: int = 0):
        """dst = 2^-halve * sum of sign * x * y over `products` [(x, y) or (x, y, sign), ...];
        x, y are symbols or float constants, sign +1 or -1; halve >= 0 extra rounding shift
        (e.g. the 1/2 of the orientation error, free in the rounding)."""
        expanded = [(p[0], p[1], p[2] if len(p) > 2 else 1) for p in self._expand(products)]
        if any(isinstance(v, str) and v in self.recips for p in expanded for v in p[:2]):
            return self._times_reciprocal(dst, fmt, expanded, halve)
        raw = []
        for pr in expanded:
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
        self.stmts.append(Stmt(dst, fmt, terms, S - fmt.frac + halve))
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


def execute(program: Program, regs: dict, batch: int, events: dict | None = None,
            on_result=None):
    """Run one link's program on integer registers (B,) -> (regs updated, saturated (B,) bool).

    Exact integer arithmetic (Python ints in object arrays), as the RTL's wide accumulator.
    events (optional dict): "pivot" (B,) bool is ORed with the reciprocal statements' pivot
    events (an operand <= 0). on_result(stmt, value before saturation) is called for every
    statement (statistics of the numerics study)."""
    sat = np.zeros(batch, dtype=bool)
    for s in program.stmts:
        if s.op == "recip":
            x = np.asarray(regs[s.terms[0].a]).astype(object) << s.terms[0].shl
            mant, expo, fl = recip.reciprocal_float(x, s.src_fmt.width, s.src_fmt.frac)
            if events is not None:
                events["pivot"] = events.get("pivot", False) | ((fl & recip.NONPOSITIVE) != 0)
            regs[s.dst] = pack_reciprocal(mant, expo)
            continue
        if s.terms[0].kind == "vr":
            t = s.terms[0]
            mant, expo = unpack_reciprocal(regs[t.b])
            acc = (_to_obj(regs[t.a]) if t.a is not None else t.imm) * mant
            sh = s.shift - expo
            right = np.maximum(sh, 1).astype(object)
            left = np.maximum(-sh, 0).astype(object)
            acc = np.where(sh > 0, (acc + (np.ones_like(right) << (right - 1))) >> right,
                           acc * (np.ones_like(left) << left)).astype(object)
            sat |= _finish(s, acc, regs, on_result)
            continue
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
        sat |= _finish(s, acc, regs, on_result)
    return regs, sat


def _finish(s, acc, regs, on_result):
    """Saturate a rounded statement result to its format, store it -> saturated (B,)."""
    if on_result is not None:
        on_result(s, acc)
    hi, lo = acc > s.fmt.max_int, acc < s.fmt.min_int
    regs[s.dst] = np.where(hi, s.fmt.max_int, np.where(lo, s.fmt.min_int, acc)).astype(np.int64)
    return np.asarray(hi | lo, dtype=bool)


def reciprocal_format(src: QFormat) -> QFormat:
    """Format of a reciprocal register of an operand in `src`: mantissa bits 0 .. MANT_FRAC,
    the signed exponent above (its range from golden.fixed.datapath.reciprocal.exp_range)."""
    lo, hi = recip.exp_range(src.width, src.frac)
    exp_bits = max(abs(lo), abs(hi)).bit_length() + 1
    return QFormat(name=f"recip_{src.name}", frac=recip.MANT_FRAC, unit="1/unit",
                   why=f"1/pivot of {src.name}: mantissa 1.{recip.MANT_FRAC} in [1, 2) and a "
                       f"{exp_bits}-bit exponent (reciprocal unit, floating form)",
                   width=recip.MANT_FRAC + 1 + exp_bits)


def pack_reciprocal(mant, expo):
    """(mantissa, exponent) -> one register word: exponent * 2^(MANT_FRAC+1) + mantissa."""
    word = _to_obj(expo) * (1 << (recip.MANT_FRAC + 1)) + _to_obj(mant)
    return np.asarray(word).astype(np.int64)


def unpack_reciprocal(word):
    """Inverse of pack_reciprocal -> (mantissa, exponent) as object arrays."""
    w = _to_obj(word)
    return w & ((1 << (recip.MANT_FRAC + 1)) - 1), w >> (recip.MANT_FRAC + 1)


@dataclass
class UnitSpec:
    """A dataflow unit: register inputs from its stream, carried state, outputs, and one
    Program per link (index = link number in the order the unit sees links)."""
    name: str
    inputs: dict                 # {symbol: QFormat} written from the input stream
    outputs: dict                # {symbol: QFormat} sent on the output stream
    carry: dict                  # {state symbol: result symbol of the previous link} (the RTL
                                 # keeps these in two register banks, hw.datapath.schedule.schedule)
    carry_fmt: dict              # {state symbol: QFormat}
    programs: list               # Program per link
    link_order: list = field(default_factory=list)   # robot link index of each program
    program_inputs: list = field(default_factory=list)   # per program, the inputs its item
                                                         # writes (empty: all, every item)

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
