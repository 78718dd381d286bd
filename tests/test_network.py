"""The network: torch model vs numpy inference, loss gradients, and learning."""
import numpy as np
import pytest
import torch
from helpers import random_local_rotations

from core.imu_sites import SITE_NAMES
from core.network import HybridCapNetwork
from training import losses
from training.export import export_arrays
from training.model import HybridCapNet, NetConfig

torch.set_num_threads(1)


def _net(tmp_path, **cfg):
    torch.manual_seed(0)
    model = HybridCapNet(NetConfig(hidden=16, dropout=0.0, **cfg)).double().eval()
    with torch.no_grad():                       # larger weights than the default init exercise the maths
        for p in model.parameters():
            p.mul_(3.0)
    np.savez(tmp_path / "net.npz", **export_arrays(model))
    return model, HybridCapNetwork(tmp_path / "net.npz", dtype=np.float64)


@pytest.mark.parametrize("cfg", [{}, {"skip": False}, {"fc_head": True}, {"num_imus": 0},
                                 {"use_keypoints": False, "use_bone_lengths": False}, {"keypoint_frame": "torso"}],
                         ids=["hybridcap", "no-skip", "transpose-fc", "rgb-only", "imu-only-no-bones", "torso-keypoints"])
def test_numpy_matches_torch_batch_and_streaming(tmp_path, template, cfg):
    model, net = _net(tmp_path, **cfg)
    rng = np.random.default_rng(1)
    x = rng.normal(size=(9, model.cfg.input_size))
    rest = template.rest_joints
    with torch.no_grad():
        ref, _ = model(torch.tensor(x)[None], torch.tensor(rest)[None])
    out, _ = net.run(x, rest)
    # NetworkOutput field -> the torch twin's output key
    twin = {"tracked_joints": "joints", "local": "local", "fk_joints": "refined", "root": "root"}
    for field, key in twin.items():
        np.testing.assert_allclose(getattr(out, field), ref[key][0].numpy(), atol=1e-5, err_msg=field)
    state = None
    for t in range(len(x)):
        step, state = net.step(x[t], rest, state)
        for field in ("fk_joints", "root", "local"):
            np.testing.assert_allclose(getattr(step, field)[0], ref[twin[field]][0, t].numpy(), atol=1e-5,
                                       err_msg=f"{field} frame {t}")
    for frames_per_call in (1, 4, 7):                   # 7: the last call a partial one
        streamed = net.run_streaming(x, rest, frames_per_call)
        np.testing.assert_allclose(streamed.fk_joints, out.fk_joints, atol=1e-9, err_msg=str(frames_per_call))


def _exported(path, seed, **cfg):
    torch.manual_seed(seed)
    model = HybridCapNet(NetConfig(hidden=16, dropout=0.0, **cfg)).double().eval()
    np.savez(path, **export_arrays(model))
    return path


def test_an_ensemble_averages_its_members_and_streams_like_its_batch(tmp_path, template):
    from core.calibration import mean_rotation
    from core.errors import InputError
    from core.kinematics import forward_kinematics
    from training.export import main as export_main
    a = _exported(tmp_path / "a.npz", 0)
    b = _exported(tmp_path / "b.npz", 1, keypoint_frame="torso")
    assert export_main(["--members", str(a), str(b), "-o", str(tmp_path / "ab.npz")]) == 0
    assert export_main(["--members", str(a), str(a), "-o", str(tmp_path / "aa.npz")]) == 0
    nets = {k: HybridCapNetwork(tmp_path / f"{k}.npz", dtype=np.float64) for k in ("a", "b", "ab", "aa")}
    assert nets["ab"].size == 2 and nets["a"].size == 1 and nets["ab"].config["members"][1]["keypoint_frame"] == "torso"
    rest = template.rest_joints
    x = np.random.default_rng(2).normal(size=(7, nets["a"].input_size))
    (oa, _), (ob, _), (ab, _), (aa, _) = (nets[k].run(x, rest) for k in ("a", "b", "ab", "aa"))
    # Twice the same network is that network.
    for field in ("tracked_joints", "local", "fk_joints", "root"):
        np.testing.assert_allclose(getattr(aa, field), getattr(oa, field), atol=1e-9, err_msg=field)
    # Two: mean joints and root, chordal-mean rotations, and the skeleton posed by those rotations.
    np.testing.assert_allclose(ab.root, (oa.root + ob.root) / 2, atol=1e-12)
    np.testing.assert_allclose(ab.tracked_joints, (oa.tracked_joints + ob.tracked_joints) / 2, atol=1e-12)
    np.testing.assert_allclose(ab.local, mean_rotation(np.stack([oa.local, ob.local])), atol=1e-12)
    np.testing.assert_allclose(ab.fk_joints, forward_kinematics(ab.local, rest - rest[0])[1], atol=1e-12)
    assert not np.allclose(ab.root, oa.root, atol=1e-3) and not np.allclose(ab.root, ob.root, atol=1e-3)
    np.testing.assert_allclose(nets["ab"].run_streaming(x, rest).fk_joints, ab.fk_joints, atol=1e-9)
    # Members that take different inputs, or an ensemble given as a member, are refused.
    c = _exported(tmp_path / "c.npz", 0, num_imus=0)
    assert export_main(["--members", str(a), str(c), "-o", str(tmp_path / "ac.npz")]) == 0
    with pytest.raises(InputError, match="differ in num_imus"):
        HybridCapNetwork(tmp_path / "ac.npz")
    with pytest.raises(SystemExit, match="already an ensemble"):
        export_main(["--members", str(tmp_path / "ab.npz"), str(a), "-o", str(tmp_path / "x.npz")])
    assert not (tmp_path / "x.npz").exists()


def _batch(template, rng, B=2, T=12, V=2):
    from core.camera import look_at
    local = random_local_rotations(rng, B * T, max_angle=0.6).reshape(B, T, 24, 3, 3)
    from core.kinematics import forward_kinematics
    G, J = forward_kinematics(local, template.rest_joints)
    root = rng.normal(size=(B, T, 3)) * 0.1 + [0, 0, 4.0]
    R = np.stack([np.stack([np.eye(3), look_at([2.0, 0, 0], [0, 0, 4.0]).R]) for _ in range(B)])
    t = np.stack([np.stack([np.zeros(3), look_at([2.0, 0, 0], [0, 0, 4.0]).t]) for _ in range(B)])
    K = np.broadcast_to(np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]]), (B, V, 3, 3))
    f = lambda a: torch.tensor(np.ascontiguousarray(a), dtype=torch.float64)
    return {"rest": f(np.broadcast_to(template.rest_joints, (B, 24, 3))), "joints": f(J - J[..., :1, :]),
            "root": f(root), "local": f(local), "global": f(G),
            "imu_ori": f(G[:, :, template.imu_sites(SITE_NAMES).bones]), "imu_acc": f(rng.normal(size=(B, T, 17, 3))),
            "views_K": f(K), "views_R": f(R), "views_t": f(t), "views_px": f(rng.uniform(0, 480, (B, V, T, 33, 2))),
            "views_conf": f(rng.uniform(0, 1, (B, V, T, 33))), "views_size": f(np.broadcast_to([640.0, 480.0], (B, V, 2)))}


def _directional(base: torch.Tensor, k: int, rng):
    """base + sum_i p_i d_i for k random directions d_i: gradcheck over p checks the
    gradient along those directions at a fraction of the cost of every element."""
    dirs = torch.tensor(rng.normal(size=(k,) + tuple(base.shape)), dtype=torch.float64)
    return lambda p: base + torch.einsum("k,k...->...", p, dirs), torch.zeros(k, dtype=torch.float64, requires_grad=True)


def test_loss_gradients(template, rng):
    batch = _batch(template, rng, B=1, T=8)
    sites, markers = template.imu_sites(SITE_NAMES), template.marker_set("blazepose33")
    make_joints, p = _directional(batch["joints"] + 0.01, 6, rng)

    def tracker(q):
        t = losses.tracker_loss(make_joints(q), batch, losses.LIMB_JOINTS, list(losses.LIMB_JOINTS))
        return losses.weighted(t, losses.TRACKER_WEIGHTS)
    assert torch.autograd.gradcheck(tracker, (p,), eps=1e-6, atol=1e-5)

    from training.model import forward_kinematics, rot6d_to_matrix
    make_d6, q6 = _directional(torch.tensor(rng.normal(size=(1, 8, 24, 6))), 6, rng)
    make_root, qr = _directional(batch["root"] + 0.01, 3, rng)

    def ik(a, b, term):
        local = rot6d_to_matrix(make_d6(a))
        G, J = forward_kinematics(local, batch["rest"])
        terms = losses.ik_loss({"local": local, "global": G, "refined": J, "root": make_root(b)}, batch, sites,
                               markers, 60.0, n=2)
        return terms[term]
    for term in losses.IK_WEIGHTS:
        assert torch.autograd.gradcheck(lambda a, b: ik(a, b, term), (q6, qr), eps=1e-6, atol=1e-5), term


def test_a_few_steps_lower_the_loss(template, tmp_path):
    from core.motion import Motion
    from training.data import batches
    from training.dataset import GenerationConfig, generate
    rng = np.random.default_rng(0)
    local = random_local_rotations(rng, 1, max_angle=0.3).repeat(90, 0)
    local[:, 18] = random_local_rotations(rng, 90, max_angle=1.0)[:, 18]      # a waving left elbow
    clips = [("c", Motion(local, np.tile([0.0, 0.9, 0.0], (90, 1)), 60.0, template.rest_joints))]
    generate(clips, tmp_path / "d", GenerationConfig(seq_len=60, stride=30, views=2, copies=1, per_shard=4))
    batch = next(batches(tmp_path / "d", 2, 40, 4, np.random.default_rng(0)))
    torch.manual_seed(0)
    model = HybridCapNet(NetConfig(hidden=32, dropout=0.0))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    sites, markers = template.imu_sites(SITE_NAMES), template.marker_set("blazepose33")
    first = None
    for _ in range(25):
        out, _ = model(batch["x"], batch["rest"])
        loss, _ = losses.phase_loss("all", out, batch, sites, markers, 60.0)
        first = float(loss) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.6 * first, (first, float(loss))


def test_a_run_starts_from_init_from_and_refuses_another_shape(template, tmp_path):
    """Fine-tuning: a new run's first epoch starts from the checkpoint's weights."""
    from core.motion import Motion
    from training.dataset import GenerationConfig, generate
    from training.train import TrainConfig, train
    rng = np.random.default_rng(0)
    local = random_local_rotations(rng, 60, max_angle=0.3)
    clips = [("c", Motion(local, np.tile([0.0, 0.9, 0.0], (60, 1)), 60.0, template.rest_joints))]
    generate(clips, tmp_path / "d", GenerationConfig(seq_len=40, stride=20, views=1, copies=1, per_shard=4))
    net = {"hidden": 16, "layers": 1, "dropout": 0.0}
    base = dict(train_data=str(tmp_path / "d"), val_data=str(tmp_path / "d"), net=net, phases=[["all", 1]],
                batch_size=2, seq_len=40, max_steps_per_epoch=1, val_sequences=1)
    train(TrainConfig(out=str(tmp_path / "a"), **{**base, "lr": 0.05}))
    start = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    train(TrainConfig(out=str(tmp_path / "b"), init_from=str(tmp_path / "a" / "checkpoint.pt"),
                      **{**base, "lr": 0.0}))                                  # lr 0: the weights stay
    after = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    for k, v in start["model"].items():
        torch.testing.assert_close(after["model"][k], v)
    train(TrainConfig(out=str(tmp_path / "fresh"), **{**base, "lr": 0.0}))        # without it: the seed's weights
    fresh = torch.load(tmp_path / "fresh" / "checkpoint.pt", weights_only=False)
    assert any(not torch.allclose(fresh["model"][k], v) for k, v in start["model"].items())
    with pytest.raises(ValueError, match="the config asks for"):
        train(TrainConfig(out=str(tmp_path / "c"), init_from=str(tmp_path / "a" / "checkpoint.pt"),
                          **{**base, "net": {**net, "hidden": 8}}))
