"""Bit-accurate model of the approximation gate (paper Sec. 4.3; RTL: hw/taskspace/gate.py).

Per matrix group g (GROUP_NAMES: J, M, Lambda; golden.fixed.taskspace.control_step.GATED) the gate
keeps the clamped joint angles q_ref[g] of the group's last update. Each step it scores the movement
since then,

    S_g = sum_i F[g][i] * d_i,   d_i = min(|q_i - q_ref[g][i]| >> DIFF_SHIFT, DIFF_MAX)

(exact integers: q in ANGLE, F[g][i] the impact factor of joint i for g in 2^-frac[g] units),
and recomputes the group when

    not enable  or  never updated since reset  or  S_g > threshold  (compared exactly:
    S_g * 2^THRESHOLD.frac > threshold * 2^(frac[g] + ANGLE.frac - DIFF_SHIFT))
    or, for Lambda only, the damping register differs from the one of its last update;

otherwise the group's registers from its last update are reused; when M and Lambda are both
recomputed, J is too (TOGETHER: such a step runs the whole program, which is faster). The score is a first-order
estimate of the group's relative change (golden.sensitivity: F = median ||dX/dq_i|| / ||X||
in 1/rad), so the threshold is a relative change (0.4: the paper's 40 %).

Impact factors come from the URDF through golden.sensitivity.impact_factors (seeded); each
group's factors are scaled so the largest fits FACTOR_BITS unsigned bits (frac[g] per robot),
so no arm's factor saturates. Counters: updates and skips per group since reset.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from golden.fixed.datapath.formats import ANGLE, QFormat

# The matrix groups (what each recomputes: golden.fixed.taskspace.control_step.GATED); bit k of
# `updated` is group k.
GROUP_NAMES = ("J", "M", "Lambda")
ALL_UPDATED = (1 << len(GROUP_NAMES)) - 1
FACTOR_BITS = 17                   # unsigned impact-factor word (one 25 x 18 DSP48E1 port)
DIFF_SHIFT = 8                     # |q - q_ref| in ANGLE units >> 8: lsb 9.5e-7 rad ...
DIFF_BITS = 24                     # ... saturated to 24 bits (16 rad): one DSP48E1 operand
DIFF_MAX = (1 << DIFF_BITS) - 1
THRESHOLD = QFormat("gate_threshold", width=32, frac=24, unit="",
                    why="relative change above which a group is recomputed (0.4: 40 %)")
LAMBDA = GROUP_NAMES.index("Lambda")
# Groups that, recomputed together, take every group with them: M and Lambda. A gated step runs
# its groups' segments one after the other, and M's and Lambda's chains in sequence took 449
# cycles on the Panda, more than a whole step (367), whose one program overlaps them; J costs
# 12 issue slots next to them. So such a step runs FULL, and `updated` says J was recomputed.
TOGETHER = (GROUP_NAMES.index("M"), LAMBDA)


def factor_words(robot) -> tuple[list[list[int]], list[int]]:
    """(F[g][i] unsigned FACTOR_BITS words, frac[g]) from the robot's impact factors."""
    from golden.sensitivity import impact_factors
    raw = impact_factors(robot)
    words, fracs = [], []
    for g in GROUP_NAMES:
        f = np.asarray(raw[g], dtype=float)
        if not np.all(np.isfinite(f)) or np.any(f < 0):
            raise ValueError(f"{robot.name}: impact factors of {g} are not finite and >= 0")
        top = max(float(f.max()), 2.0 ** -FACTOR_BITS)
        frac = FACTOR_BITS - 1 - int(np.floor(np.log2(top)))   # largest word in [2^16, 2^17)
        w = [min(int(round(x * 2.0 ** frac)), (1 << FACTOR_BITS) - 1) for x in f]
        words.append(w)
        fracs.append(frac)
    return words, fracs


def threshold_word(threshold: float) -> int:
    """A relative-change threshold -> THRESHOLD word; raises outside [0, max]."""
    t = float(threshold)
    if not np.isfinite(t) or t < 0 or t > THRESHOLD.max_value:
        raise ValueError(f"gate threshold must be finite and in [0, {THRESHOLD.max_value:.4g}]")
    return int(round(t * 2.0 ** THRESHOLD.frac))


def _cached_factors(robot, _cache={}):
    key = id(robot)
    if key not in _cache:
        _cache[key] = (robot, factor_words(robot))
    return _cache[key][1]


@dataclass
class GateState:
    """What the gate keeps between steps (the RTL's registers): per group q_ref, whether it
    was ever updated since reset; the damping of Lambda's last update; the counters."""
    n: int
    q_ref: list = None
    valid: list = field(default_factory=lambda: [False] * len(GROUP_NAMES))
    damping_ref: int = 0
    updates: list = field(default_factory=lambda: [0] * len(GROUP_NAMES))
    skips: list = field(default_factory=lambda: [0] * len(GROUP_NAMES))

    def __post_init__(self):
        if self.q_ref is None:
            self.q_ref = [[0] * self.n for _ in GROUP_NAMES]


def scores(robot, q, q_ref, factors=None) -> list[int]:
    """S_g for clamped q (ANGLE ints, n) against q_ref[g] (exact integers); factors: the
    FACTORS registers (G x n words at factor_words' binary points), None = the URDF's."""
    F = _cached_factors(robot)[0] if factors is None else factors
    out = []
    for g in range(len(GROUP_NAMES)):
        d = [min(abs(int(a) - int(b)) >> DIFF_SHIFT, DIFF_MAX) for a, b in zip(q, q_ref[g])]
        out.append(sum(f * x for f, x in zip(F[g], d)))
    return out


def over(robot, g: int, score: int, threshold: int) -> bool:
    """score > threshold, both exact (the RTL's comparison)."""
    _, fracs = _cached_factors(robot)
    return (score << THRESHOLD.frac) > (threshold << (fracs[g] + ANGLE.frac - DIFF_SHIFT))


def decided(wanted: int) -> int:
    """The `updated` bits the gate decides when the groups in `wanted` are due (TOGETHER)."""
    if all(wanted >> g & 1 for g in TOGETHER):
        return ALL_UPDATED
    return wanted


def decide(robot, state: GateState, q, damping: int, threshold: int, enable: bool,
           factors=None) -> int:
    """One step: -> `updated` bits (bit g: group g recomputed); updates state in place."""
    s = scores(robot, q, state.q_ref, factors)
    upd = [not enable or not state.valid[g] or over(robot, g, s[g], threshold)
           or (g == LAMBDA and int(damping) != state.damping_ref)
           for g in range(len(GROUP_NAMES))]
    wanted = decided(sum(1 << g for g, u in enumerate(upd) if u))  # TOGETHER: every group
    upd = [bool(wanted >> g & 1) for g in range(len(GROUP_NAMES))]
    bits = 0
    for g in range(len(GROUP_NAMES)):
        if upd[g]:
            bits |= 1 << g
            state.q_ref[g] = [int(x) for x in q]
            state.valid[g] = True
            state.updates[g] += 1
            if g == LAMBDA:
                state.damping_ref = int(damping)
        else:
            state.skips[g] += 1
    return bits
