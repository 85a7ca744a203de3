"""Corki's policy head and the per-frame baseline, one module (synthetic tasks, not CALVIN).

    obs (B, W, OBS_DIM) --normalise (training mean / std; a dimension constant in training
        gets std 1, see `normalisation_std`)--> token encoder (MLP -> token_dim)
        frames the robot skipped: the token is replaced by one learned mask embedding
        (std 0.02 init), in training and at inference
    [close_loop: concatenated with a cheap encoding of an intermediate observation sent back
     during the previous trajectory, or a learned "none" vector]
    -> LSTM (layers x hidden) over the window (W = 12 frames), one output per frame
    variant "corki":    six MLP heads (x, y, z, 3 orientation), 4 cubic coefficients each
                        -> N = 9 future points; gripper MLP head, N logits
    variant "baseline": RoboFlamingo's per-frame 7-D action. head "per_channel" (default):
                        the same six per-channel MLP heads as Corki, one value each (tanh,
                        +-1 = CALVIN's clip), and the same gripper MLP head, one logit; so the
                        baseline and Corki-1 differ only in the output (one action vs a 9-point
                        trajectory), as in the paper. head "shared" (the head ablation): one
                        MLP head -> 6 pose values (tanh) + 1 gripper logit.

Time basis. Point k (k = 1..N, displacement after k steps) sits at normalised time
tau_k = (k - 1) / (N - 1) in [0, 1], and each channel is r(tau) = sum_i b_i B_i(tau) with the
cubic Bernstein basis B_i(tau) = C(3, i) tau^i (1 - tau)^(3 - i). The coefficients are control
points in the points' own units (bounded: b = bound * tanh(raw / bound), bound = 1.5 N, so the
curve, inside their convex hull, cannot exceed that), r(0) = b_0 is the first step and r(1) = b_3
the last. Corki's code uses monomials of the integer step t = 0..8: the 9 x 4 design matrix has a
condition number of 913 against 4.6 for this one (`basis_condition`), and its coefficients differ
by orders of magnitude in scale. `monomial_coefficients` converts to the monomial form that
policy.export and golden.trajectory use.

Points are cumulative scaled rel-action pose deltas from the current pose (policy/actions.py).
Loss (`loss`): Huber (delta 1) on the N x 6 points + 0.01 x BCE on the N gripper outputs, means
over all window frames. Huber rather than MSE, as Corki's code does: in scaled units an error of 1
is 2 cm, so near the targets it is MSE, and the rare large errors (a wrong phase of a task early
in training) do not dominate the gradient. The 0.01 weight is Corki's and RoboFlamingo's; the
baseline is trained with the same loss on its one point, so the comparison is like for like.

Bad input raises ValueError: a wrong observation width, NaN / inf observations, a checkpoint whose
config does not match its weights or this code.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from math import comb

import numpy as np
import torch
from torch import nn

from policy.sim import OBS_DIM

GRIPPER_WEIGHT = 0.01
HUBER_DELTA = 1.0
CONSTANT_STD = 1e-6     # a training std at or below this marks a dimension constant in training
HEADS = ("per_channel", "shared")
ADDED_LATER = {"obs_delay": 0}   # config keys added after checkpoints were written, and the value
                                 # those checkpoints were trained with


def normalisation_std(std) -> torch.Tensor:
    """The std the observations are divided by: the training std, except that a dimension
    constant in training (std <= CONSTANT_STD) gets 1, so a change of x in it at evaluation
    enters the encoder as x. (The previous clamp at 1e-3 multiplied it by 1000: the tool's tilt,
    ee_R[2, 0] and ee_R[2, 1], is exactly 0 in every training frame, and a 0.9 degree tilt at
    evaluation became an input of about 16.)"""
    std = torch.as_tensor(std, dtype=torch.float32)
    return torch.where(std > CONSTANT_STD, std, torch.ones_like(std))


@dataclass(frozen=True)
class PolicyConfig:
    """Hyper-parameters of one policy variant (baseline, Corki-T, Corki-ADAP, close-loop)."""
    variant: str = "corki"       # "corki" | "baseline"
    head: str = "per_channel"    # "per_channel" | "shared" (baseline head ablation only)
    take: int = 5                # steps executed per inference (Corki-T); baseline: 1
    adaptive: bool = False       # Corki-ADAP: take = adaptive_length(...) <= n_points
    close_loop: bool = False     # paper Sec. 3.4 close-loop feature
    obs_dim: int = OBS_DIM
    token_dim: int = 64
    hidden: int = 128
    layers: int = 2
    head_hidden: int = 128
    dropout: float = 0.1
    window: int = 12
    n_points: int = 9
    cl_dim: int = 16
    obs_delay: int = 0           # the "late observations" condition: frames an observation
                                 # takes to reach the policy (0: the standard condition)
    adaptive_threshold_train: float = 0.3   # scaled units (0.3 = 6 mm), Corki's training value
    adaptive_threshold_eval: float = 0.5    # 1 cm, Corki's evaluation value

    def __post_init__(self):
        if self.variant not in ("corki", "baseline"):
            raise ValueError(f"variant must be 'corki' or 'baseline', got {self.variant!r}")
        if self.head not in HEADS:
            raise ValueError(f"head must be one of {HEADS}, got {self.head!r}")
        if self.head == "shared" and self.variant != "baseline":
            raise ValueError("the shared head is the baseline's head ablation; Corki's heads are "
                             "per channel")
        if self.variant == "baseline" and (self.take != 1 or self.adaptive or self.close_loop):
            raise ValueError("the per-frame baseline takes exactly 1 step per inference, "
                             "without adaptive length or close-loop features")
        if not 1 <= self.take <= self.n_points:
            raise ValueError(f"take must be in 1..{self.n_points}, got {self.take}")
        if not 0 <= self.obs_delay < self.window:
            raise ValueError(f"obs_delay must be in 0..{self.window - 1}, got {self.obs_delay}")
        for name in ("obs_dim", "token_dim", "hidden", "layers", "head_hidden", "window",
                     "n_points", "cl_dim"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def outputs(self) -> int:
        """Points predicted per inference."""
        return 1 if self.variant == "baseline" else self.n_points

    @property
    def name(self) -> str:
        late = f" late{self.obs_delay}" if self.obs_delay else ""
        if self.variant == "baseline":
            return ("baseline" if self.head == "per_channel" else "baseline-shared") + late
        return ("Corki-ADAP" if self.adaptive else f"Corki-{self.take}") + (
            "+CL" if self.close_loop else "") + late

    @classmethod
    def from_dict(cls, d: dict) -> "PolicyConfig":
        known = {f.name for f in fields(cls)}
        d = {**ADDED_LATER, **d}       # checkpoints written before these keys existed
        unknown, missing = set(d) - known, known - set(d)
        if unknown or missing:
            raise ValueError(f"checkpoint config does not match this code: unknown keys "
                             f"{sorted(unknown)}, missing keys {sorted(missing)}")
        return cls(**d)


def bernstein(n_points: int) -> np.ndarray:
    """(n_points, 4) cubic Bernstein basis at tau_k = (k - 1) / (n_points - 1)."""
    tau = np.linspace(0.0, 1.0, n_points)[:, None] if n_points > 1 else np.zeros((1, 1))
    i = np.arange(4)[None, :]
    return np.array([comb(3, j) for j in range(4)])[None, :] * tau ** i * (1 - tau) ** (3 - i)


def basis_condition(n_points: int = 9) -> tuple[float, float]:
    """Condition numbers of (Corki's monomial basis in integer steps, this Bernstein basis)."""
    t = np.arange(n_points, dtype=float)[:, None]
    return float(np.linalg.cond(t ** np.arange(4))), float(np.linalg.cond(bernstein(n_points)))


def monomial_coefficients(control: np.ndarray) -> np.ndarray:
    """Bernstein control points (..., 4) -> monomial coefficients (..., 4) in tau (c_0..c_3)."""
    b0, b1, b2, b3 = np.moveaxis(np.asarray(control, dtype=float), -1, 0)
    return np.stack([b0, 3 * (b1 - b0), 3 * (b0 - 2 * b1 + b2), b3 - 3 * b2 + 3 * b1 - b0], -1)


class GroupedMLP(nn.Module):
    """G independent MLPs (inp -> hidden -> hidden -> out, ReLU) evaluated as batched matrix
    products: the same functions as G separate heads, in 3 kernel calls instead of 3 G."""

    def __init__(self, groups, inp, hidden, out):
        super().__init__()
        dims = [inp, hidden, hidden, out]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:]):
            w = torch.empty(groups, a, b)
            for g in range(groups):   # nn.Linear's default initialisation, per head
                nn.init.kaiming_uniform_(w[g].T, a=5 ** 0.5)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.empty(groups, b).uniform_(-a ** -0.5, a ** -0.5)))

    def forward(self, x):
        """x (..., inp) -> (..., groups, out)."""
        h = x.unsqueeze(-2)                                         # (..., 1, inp)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.einsum("...gi,gio->...go", h.expand(*h.shape[:-2], w.shape[0], h.shape[-1])
                             if i == 0 else h, w) + b
            if i < len(self.weights) - 1:
                h = torch.relu(h)
        return h


def _mlp(inp, hidden, out, depth=2):
    layers, width = [], inp
    for _ in range(depth):
        layers += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    return nn.Sequential(*layers, nn.Linear(width, out))


class TrajectoryPolicy(nn.Module):
    """The policy head (paper Sec. 3): encoder, LSTM, per-channel trajectory heads (cubic
    coefficients) or the baseline's one-action heads, gripper head; observations normalised
    with the training statistics (constant dimensions get std 1)."""
    def __init__(self, cfg: PolicyConfig, obs_mean=None, obs_std=None):
        super().__init__()
        self.cfg = cfg
        mean = torch.zeros(cfg.obs_dim) if obs_mean is None else torch.as_tensor(obs_mean).float()
        std = torch.ones(cfg.obs_dim) if obs_std is None else torch.as_tensor(obs_std).float()
        self.register_buffer("obs_mean", mean.clone())
        self.register_buffer("obs_std", normalisation_std(std).clone())
        self.encoder = nn.Sequential(nn.Linear(cfg.obs_dim, cfg.token_dim), nn.GELU(),
                                     nn.Linear(cfg.token_dim, cfg.token_dim),
                                     nn.LayerNorm(cfg.token_dim))
        self.mask_embedding = nn.Parameter(torch.randn(cfg.token_dim) * 0.02)
        lstm_in = cfg.token_dim
        if cfg.close_loop:
            self.cl_encoder = nn.Sequential(nn.Linear(cfg.obs_dim, cfg.cl_dim), nn.Tanh())
            self.cl_none = nn.Parameter(torch.randn(cfg.cl_dim) * 0.02)
            lstm_in += cfg.cl_dim
        self.lstm = nn.LSTM(lstm_in, cfg.hidden, cfg.layers, batch_first=True,
                            dropout=cfg.dropout if cfg.layers > 1 else 0.0)
        if cfg.variant == "corki":
            self.pose_heads = GroupedMLP(6, cfg.hidden, cfg.head_hidden, 4)   # x y z, 3 orient.
            self.gripper_head = _mlp(cfg.hidden, cfg.head_hidden, cfg.n_points, depth=1)
            self.register_buffer("basis", torch.as_tensor(bernstein(cfg.n_points)).float())
            self.bound = 1.5 * cfg.n_points
        elif cfg.head == "per_channel":     # Corki-1's heads with one output each
            self.pose_heads = GroupedMLP(6, cfg.hidden, cfg.head_hidden, 1)
            self.gripper_head = _mlp(cfg.hidden, cfg.head_hidden, 1, depth=1)
        else:
            self.action_head = _mlp(cfg.hidden, cfg.head_hidden, 7)

    def _check(self, obs):
        if obs.ndim != 3 or obs.shape[-1] != self.cfg.obs_dim:
            raise ValueError(f"observations must be (B, W, {self.cfg.obs_dim}), got "
                             f"{tuple(obs.shape)}")
        if not torch.isfinite(obs).all():
            raise ValueError("observations contain NaN or inf")

    def forward(self, obs, real, cl_obs=None, cl_flag=None):
        """obs (B, W, D), real (B, W) bool (False: skipped frame, mask embedding).

        Returns (points (B, W, P, 6), grip_logits (B, W, P), coeffs (B, W, 6, 4) or None) with
        P = cfg.outputs; close_loop models also take cl_obs (B, W, D) and cl_flag (B, W) bool.
        """
        obs = torch.as_tensor(obs, dtype=torch.float32)
        self._check(obs)
        real = torch.as_tensor(real, dtype=torch.bool)
        if real.shape != obs.shape[:2]:
            raise ValueError(f"real mask must be {tuple(obs.shape[:2])}, got {tuple(real.shape)}")
        tok = self.encoder((obs - self.obs_mean) / self.obs_std)
        tok = torch.where(real[..., None], tok, self.mask_embedding.expand_as(tok))
        if self.cfg.close_loop:
            if cl_obs is None:
                cl_obs, cl_flag = torch.zeros_like(obs), torch.zeros_like(real)
            cl_obs = torch.as_tensor(cl_obs, dtype=torch.float32)
            self._check(cl_obs)
            cl_flag = torch.as_tensor(cl_flag, dtype=torch.bool) & real
            cl = self.cl_encoder((cl_obs - self.obs_mean) / self.obs_std)
            cl = torch.where(cl_flag[..., None], cl, self.cl_none.expand_as(cl))
            tok = torch.cat([tok, cl], dim=-1)
        h, _ = self.lstm(tok)
        if self.cfg.variant == "corki":
            raw = self.pose_heads(h)                                            # (B, W, 6, 4)
            coeffs = self.bound * torch.tanh(raw / self.bound)
            points = torch.einsum("kc,bwdc->bwkd", self.basis, coeffs)
            return points, self.gripper_head(h), coeffs
        if self.cfg.head == "per_channel":
            pose = torch.tanh(self.pose_heads(h)[..., 0])                        # (B, W, 6)
            return pose[..., None, :], self.gripper_head(h), None
        a = self.action_head(h)
        return torch.tanh(a[..., None, :6]), a[..., 6:7], None


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def loss(points, grip_logits, target_points, target_grip):
    """Huber(delta 1) on the points + GRIPPER_WEIGHT x BCE on the gripper (module docstring)."""
    P = points.shape[-2]
    pose = nn.functional.huber_loss(points, target_points[..., :P, :], delta=HUBER_DELTA)
    grip = nn.functional.binary_cross_entropy_with_logits(grip_logits, target_grip[..., :P])
    return pose + GRIPPER_WEIGHT * grip, pose, grip


def save_checkpoint(path, model: TrajectoryPolicy, **extra) -> None:
    torch.save({"config": asdict(model.cfg), "state_dict": model.state_dict(), **extra}, path)


def load_checkpoint(path, expect: dict | None = None):
    """(model, checkpoint dict). ValueError if the config does not match the weights, this code,
    or the `expect`ed fields (e.g. {"obs_dim": OBS_DIM})."""
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:           # missing, not a torch file, truncated: one clear line
        raise ValueError(f"{path}: cannot load a checkpoint ({type(exc).__name__}: {exc})") \
            from None
    if not isinstance(ckpt, dict) or "config" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{path}: not a policy checkpoint (no config / state_dict)")
    cfg = PolicyConfig.from_dict(dict(ckpt["config"]))
    expect = {"obs_dim": OBS_DIM, **(expect or {})}
    for k, v in expect.items():
        if getattr(cfg, k) != v:
            raise ValueError(f"{path}: checkpoint config {k} = {getattr(cfg, k)!r}, expected {v!r}")
    model = TrajectoryPolicy(cfg)
    try:
        model.load_state_dict(ckpt["state_dict"], strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{path}: checkpoint config does not match its weights: {exc}") from exc
    model.eval()
    return model, ckpt
