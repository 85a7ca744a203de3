"""Policy model, loss, training and checkpoints (policy/model.py, policy/train.py)."""
import numpy as np
import pytest
import torch

from policy import data
from policy.model import (PolicyConfig, TrajectoryPolicy, basis_condition, bernstein,
                          load_checkpoint, monomial_coefficients, parameter_count, save_checkpoint)
from policy.sim import OBS_DIM
from policy.train import WindowSampler, train

SEED = 7
SMALL = dict(token_dim=16, hidden=32, layers=1, head_hidden=32)


@pytest.fixture(scope="module")
def sets():
    print(f"data seed {SEED}")
    return data.generate(SEED, {"train": 3, "val": 1})


def obs_batch(B=2, W=12, seed=0):
    return torch.as_tensor(np.random.default_rng(seed).normal(size=(B, W, OBS_DIM)),
                           dtype=torch.float32)


def test_shapes_of_corki_and_baseline():
    torch.manual_seed(0)
    obs, real = obs_batch(), torch.ones(2, 12, dtype=torch.bool)
    pts, grip, coeffs = TrajectoryPolicy(PolicyConfig(**SMALL))(obs, real)
    assert pts.shape == (2, 12, 9, 6) and grip.shape == (2, 12, 9) and coeffs.shape == (2, 12, 6, 4)
    pts, grip, coeffs = TrajectoryPolicy(PolicyConfig(variant="baseline", take=1, **SMALL))(obs, real)
    assert pts.shape == (2, 12, 1, 6) and grip.shape == (2, 12, 1) and coeffs is None
    assert torch.all(pts.abs() <= 1.0)


def test_points_are_the_cubic_of_the_coefficients():
    torch.manual_seed(0)
    model = TrajectoryPolicy(PolicyConfig(**SMALL))
    pts, _, coeffs = model(obs_batch(), torch.ones(2, 12, dtype=torch.bool))
    mono = monomial_coefficients(coeffs.detach().numpy())             # (2, 12, 6, 4)
    tau = np.linspace(0, 1, 9)
    want = np.einsum("kc,bwdc->bwkd", tau[:, None] ** np.arange(4), mono)
    assert np.allclose(pts.detach().numpy(), want, atol=1e-5)
    assert torch.all(coeffs.abs() <= 1.5 * 9)


def test_bernstein_basis_is_better_conditioned_than_integer_monomials():
    mono, bern = basis_condition(9)
    assert bern < 10 and mono > 100 * bern
    assert np.allclose(bernstein(9).sum(axis=1), 1.0)


def test_skipped_frames_see_only_the_mask_embedding():
    torch.manual_seed(0)
    model = TrajectoryPolicy(PolicyConfig(**SMALL)).eval()
    obs = obs_batch(1)
    real = torch.ones(1, 12, dtype=torch.bool)
    real[0, 3:8] = False
    other = obs.clone()
    other[0, 3:8] = 123.0                     # what a skipped frame holds must not matter
    with torch.no_grad():
        a, b = model(obs, real)[0], model(other, real)[0]
        c = model(other, torch.ones(1, 12, dtype=torch.bool))[0]
    assert torch.equal(a, b)
    assert not torch.allclose(a[0, -1], c[0, -1])
    assert 0.005 < model.mask_embedding.detach().std().item() < 0.05


@pytest.mark.parametrize("bad, match", [
    (torch.zeros(1, 12, OBS_DIM + 1), "observations must be"),
    (torch.zeros(12, OBS_DIM), "observations must be"),
    (torch.full((1, 12, OBS_DIM), float("nan")), "NaN or inf"),
    (torch.full((1, 12, OBS_DIM), float("inf")), "NaN or inf"),
])
def test_bad_observations_are_refused(bad, match):
    model = TrajectoryPolicy(PolicyConfig(**SMALL))
    with pytest.raises(ValueError, match=match):
        model(bad, torch.ones(bad.shape[:2] if bad.ndim == 3 else (1, 12), dtype=torch.bool))


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="take"):
        PolicyConfig(take=10)
    with pytest.raises(ValueError, match="baseline"):
        PolicyConfig(variant="baseline", take=5)
    with pytest.raises(ValueError, match="variant"):
        PolicyConfig(variant="transformer")


def test_checkpoint_round_trip_and_mismatches(tmp_path):
    torch.manual_seed(0)
    model = TrajectoryPolicy(PolicyConfig(**SMALL))
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, note="x")
    back, ckpt = load_checkpoint(path)
    assert back.cfg == model.cfg and ckpt["note"] == "x"
    for k, v in model.state_dict().items():
        assert torch.equal(v, back.state_dict()[k])
    # config says one thing, weights another
    ckpt = torch.load(path, weights_only=False)
    ckpt["config"]["hidden"] = 64
    torch.save(ckpt, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="does not match its weights"):
        load_checkpoint(tmp_path / "bad.pt")
    # a config key this code does not know
    ckpt = torch.load(path, weights_only=False)
    ckpt["config"]["heads"] = 7
    torch.save(ckpt, tmp_path / "bad2.pt")
    with pytest.raises(ValueError, match="unknown keys"):
        load_checkpoint(tmp_path / "bad2.pt")
    # an observation width other than this simulator's
    ckpt = TrajectoryPolicy(PolicyConfig(obs_dim=OBS_DIM - 1, **SMALL))
    save_checkpoint(tmp_path / "bad3.pt", ckpt)
    with pytest.raises(ValueError, match="obs_dim"):
        load_checkpoint(tmp_path / "bad3.pt")
    torch.save({"weights": 1}, tmp_path / "bad4.pt")
    with pytest.raises(ValueError, match="not a policy checkpoint"):
        load_checkpoint(tmp_path / "bad4.pt")


@pytest.mark.parametrize("cfg", [PolicyConfig(take=3, **SMALL), PolicyConfig(adaptive=True, **SMALL),
                                 PolicyConfig(take=5, close_loop=True, **SMALL)])
def test_training_masks_follow_the_inference_schedule(sets, cfg):
    sampler = WindowSampler(sets["train"], cfg, np.random.default_rng(SEED))
    for f in sampler.starts[:40]:
        real, prev = sampler.schedule(f)
        if cfg.adaptive:
            frames = f + np.flatnonzero(real)
            gaps = np.diff(frames)
            assert np.all(gaps == sampler.lengths[frames[:-1]])
            assert np.all((gaps >= 1) & (gaps <= 9))
        else:
            assert len(set(np.flatnonzero(real) % cfg.take)) == 1
    o, r, c, cf, p, g = sampler.batch(8)
    assert o.shape == (8, 12, OBS_DIM) and p.shape == (8, 12, 9, 6) and g.shape == (8, 12, 9)
    if cfg.close_loop:
        assert torch.all(~cf | r)             # features only ride on real frames


@pytest.mark.parametrize("variant", ["corki", "baseline"])
def test_a_short_training_run_lowers_the_loss(sets, variant):
    cfg = PolicyConfig(variant=variant, take=5 if variant == "corki" else 1, **SMALL)
    # the loss is measured on fixed windows of the training demonstrations: this proves the
    # optimisation works; generalisation is the sweep's business
    model, history = train(cfg, {"train": sets["train"], "val": sets["train"]}, steps=240,
                           batch=16, lr=5e-3, seed=SEED, threads=1, progress=False, eval_every=60)
    print(variant, history["val_initial"], history["val"])
    assert history["val"][-1] < 0.7 * history["val_initial"]


def test_a_dimension_constant_in_training_enters_as_its_change_not_1000_times_it():
    rng = np.random.default_rng(SEED)
    print(f"numpy seed {SEED}")
    obs = rng.normal(size=(500, OBS_DIM))
    obs[:, 5] = 0.0                                   # like ee_R[2, 0]: constant in training
    obs[:, 8] = -0.25                                 # a constant other than 0
    model = TrajectoryPolicy(PolicyConfig(**SMALL), obs.mean(0), obs.std(0))
    assert model.obs_std[5] == 1.0 and model.obs_std[8] == 1.0
    assert torch.allclose(model.obs_std[:5], torch.as_tensor(obs.std(0)[:5]).float())
    probe = torch.as_tensor(obs[:1], dtype=torch.float32).clone()
    probe[0, 5] += 0.016                              # ~0.9 degrees of tilt
    probe[0, 8] -= 0.016
    normalised = (probe - model.obs_mean) / model.obs_std
    assert torch.all(normalised[0, [5, 8]].abs() <= 0.016 + 1e-6)


def test_the_tilt_is_constant_in_the_training_demonstrations_and_gets_std_1(sets):
    sampler = WindowSampler(sets["train"], PolicyConfig(**SMALL), np.random.default_rng(SEED))
    std = sampler.obs.std(0)
    tilt = [5, 8]                                     # ee_R[2, 0], ee_R[2, 1] (policy.sim)
    assert np.all(std[tilt] == 0.0)
    model = TrajectoryPolicy(PolicyConfig(**SMALL), sampler.obs.mean(0), std)
    assert torch.all(model.obs_std[tilt] == 1.0)
    assert torch.all(model.obs_std == torch.where(torch.as_tensor(std > 0), torch.as_tensor(std).float(),
                                                  torch.tensor(1.0)))


def test_baseline_and_corki1_parameter_counts_are_within_10_percent():
    base = TrajectoryPolicy(PolicyConfig(variant="baseline", take=1))
    corki = TrajectoryPolicy(PolicyConfig(take=1))
    shared = TrajectoryPolicy(PolicyConfig(variant="baseline", head="shared", take=1))
    pb, pc, ps = (parameter_count(m) for m in (base, corki, shared))
    print(f"parameters: baseline {pb}, Corki-1 {pc}, baseline-shared {ps}")
    assert abs(pb - pc) <= 0.1 * pc
    assert ps < 0.7 * pc                  # the ablation is the small one-head model


def test_baseline_differs_from_corki1_only_in_the_output_layers():
    base = TrajectoryPolicy(PolicyConfig(variant="baseline", take=1)).state_dict()
    corki = TrajectoryPolicy(PolicyConfig(take=1)).state_dict()
    corki.pop("basis")                                # Corki's fixed cubic basis (a buffer)
    assert base.keys() == corki.keys()
    out_layers = {"pose_heads.weights.2", "pose_heads.biases.2", "gripper_head.2.weight",
                  "gripper_head.2.bias"}
    for k in base:
        if k in out_layers:
            assert base[k].shape != corki[k].shape, k
        else:
            assert base[k].shape == corki[k].shape, k
    assert base["pose_heads.weights.2"].shape == (6, 128, 1)      # one value per channel
    assert corki["pose_heads.weights.2"].shape == (6, 128, 4)     # four cubic coefficients


def test_the_shared_head_is_only_the_baselines_ablation():
    with pytest.raises(ValueError, match="ablation"):
        PolicyConfig(head="shared")
    with pytest.raises(ValueError, match="head"):
        PolicyConfig(variant="baseline", take=1, head="two")
    assert PolicyConfig(variant="baseline", take=1, head="shared").name == "baseline-shared"
    assert PolicyConfig(variant="baseline", take=1).name == "baseline"
