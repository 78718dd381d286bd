"""The evaluation command: tables, orderings and plots from whatever networks exist."""
import json
import shutil

import numpy as np
from helpers import random_clips

from core.network import NETWORK_PATH
from training import eval_tables
from training.dataset import GenerationConfig, generate


def test_eval_tables_on_a_tiny_split(template, tmp_path, rng):
    generate(random_clips(template, rng, n=1, frames=150), tmp_path / "split",
             GenerationConfig(seq_len=90, stride=60, views=2, copies=1, per_shard=4, seed=3, time_scale=(1.0, 1.0)))
    runs = tmp_path / "runs"
    (runs / "ours").mkdir(parents=True)
    shutil.copy(NETWORK_PATH, runs / "ours" / "weights.npz")          # only "ours": other rows are left out
    out = tmp_path / "docs"
    assert eval_tables.main(["--data", str(tmp_path / "split"), "--runs", str(runs), "--out", str(out),
                             "--mode", "streaming"]) == 0
    text = (out / "evaluation.md").read_text()
    assert "missing (rows left out): imu12, imu2, imu_only, no_bone_lengths, no_skip, rgb_only" in text
    assert "| HybridCap network (4 IMUs + RGB) |" in text and "| w/o inference module (optimisation only) |" in text
    assert "| RGB only (network) |" not in text
    assert "the 4-IMU hybrid beats RGB only: not measured here" in text
    res = json.loads((out / "evaluation.json").read_text())["synthetic"]
    full, net = res["HybridCap (network + optimisation)"], res["HybridCap network (4 IMUs + RGB)"]
    # (random poses, so the numbers are poor; the shapes and bookkeeping are what is checked here)
    assert all(np.isfinite(full[k]) for k in ("mpjpe_mm", "pa_mpjpe_mm", "pck_0.2", "accel_err", "limbs_mm"))
    assert 0 < full["mpjpe_mm"] < 500 and full["limbs_mm"] > 0 and full["torso_mm"] > 0
    assert res["w/o optimisation"] == net                             # the same thing, measured twice
    assert (out / "evaluation_synthetic.png").stat().st_size > 5000


def test_orderings_say_whether_each_holds():
    res = {"HybridCap network (4 IMUs + RGB)": {"mpjpe_mm": 80.0}, "RGB only (network)": {"mpjpe_mm": 120.0},
           "4 IMUs only, TransPose-style (network)": {"mpjpe_mm": 79.0}}
    lines = "\n".join(eval_tables.orderings(res))
    assert "beats RGB only: holds (80.0 vs 120.0" in lines
    assert "beats 4 IMUs only: does NOT hold (80.0 vs 79.0" in lines
    assert "12 IMUs beat 4: not measured here" in lines


def test_every_take_and_every_condition_is_reported(tmp_path):
    takes = []
    for name, axes in (("a", []), ("b", ["pitch"]), ("c", ["pitch", "held_poses"])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "gt.json").write_text(json.dumps({"conditions": {"axes": axes}}))
        takes.append(tmp_path / name)
    row = "HybridCap (network + optimisation)"
    per = {row: [{"mpjpe_mm": 50.0, "pa_mpjpe_mm": 40.0}, {"mpjpe_mm": 70.0, "pa_mpjpe_mm": 45.0},
                 {"mpjpe_mm": 90.0, "pa_mpjpe_mm": 60.0}]}
    text = "\n".join(eval_tables.per_take_markdown(takes, per))
    assert "| c | pitch, held_poses | 90.0 / 60.0 |" in text and "| a | none | 50.0 / 40.0 |" in text
    assert "| pitch | 2 | 80.0 |" in text and "| held_poses | 1 | 90.0 |" in text and "| none | 1 | 50.0 |" in text


def test_the_evaluation_refines_offline_with_the_contact_term_as_the_capture_does(template, monkeypatch):
    """run_row hands the refiner the ground found on the network's motion (offline; with the row's
    own IMUs as the cue, none for the row without inertial terms), and none when streaming or when
    there is no network motion to find it on."""
    from core.imu_sites import subset
    frames, sites = 12, tuple(subset("4"))
    out = eval_tables.tpose_output(frames, template.rest_joints)

    class Net:
        num_imus = 4

        def run(self, x, rest):
            return out, None

    got = []

    def refine(out_, root, *args, ground=None, **kwargs):
        got.append(ground)
        return out_.local, root

    monkeypatch.setattr(eval_tables, "refine_motion", refine)
    monkeypatch.setattr(eval_tables, "network_root", lambda *a, **k: np.zeros((frames, 3)))
    inputs = {"canonical": np.zeros((frames, 33, 2)), "confidence": np.ones((frames, 33)),
              "ori": np.tile(np.eye(3), (frames, 4, 1, 1)), "acc": np.zeros((frames, 4, 3)),
              "observed": np.ones((frames, 4), bool), "sites": sites, "body": template, "fps": 30.0,
              "ground": lambda joints, cue: ("ground", len(joints), tuple(cue))}
    rows = {r.label: r for r in eval_tables.ROWS}
    nets = {"ours": Net()}
    x_for = lambda n: None
    eval_tables.run_row(rows["HybridCap (network + optimisation)"], nets, x_for, inputs, "offline")
    eval_tables.run_row(rows["w/o inertial terms (E_acc, E_ori off)"], nets, x_for, inputs, "offline")
    eval_tables.run_row(rows["HybridCap (network + optimisation)"], nets, x_for, inputs, "streaming")
    eval_tables.run_row(rows["w/o inference module (optimisation only)"], nets, x_for, inputs, "offline")
    assert got == [("ground", frames, sites), ("ground", frames, ()), None, None]
