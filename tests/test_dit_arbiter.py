"""The DiT arbiter: adaLN-Zero blocks, the feasibility mask, imitation that fits recorded
demonstrations, deterministic training, the diffusion head, the policy's decisions, and
refused checkpoints, demonstration files and configs."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest
import torch

from arch_bt.demo.hdf5 import DemoFileError, read_demos
from arch_bt.engine import Option, PolicyError, PolicyInputs, make_policy
from arch_bt.engine.arbiter import Observation
from arch_bt.errors import ConfigError
from arch_bt.geometry import Pose
from arch_bt.tasks import load_task
from arch_dit.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from arch_dit.dataset import episode_samples, to_batch
from arch_dit.features import TaskGraph
from arch_dit.model import ArbiterDiT, DiTBlock
from arch_dit.policy import DiTPolicy
from arch_dit.train import TrainConfig, _model_config, evaluate, fit, load_config, train_arbiter
from tests.conftest import REPO

DEMOS = REPO / "data" / "demos_beam_10.hdf5"
BEAM = REPO / "tasks" / "beam.yaml"


@pytest.fixture(scope="module")
def beam_demos():
    return read_demos(DEMOS, lowdim=False)


def three_demo_batch(ds, history=4):
    task = load_task(BEAM)
    graph = TaskGraph.from_task(task, ds.vocab.parts)
    eps = [e for e in ds.episodes if e.attrs["success"]][:3]
    samples = []
    for e in eps:
        samples += episode_samples(e, graph, len(ds.vocab.skills), history)
    return to_batch(samples)


def test_an_adaln_zero_block_starts_as_the_identity():
    torch.manual_seed(0)
    blk = DiTBlock(32, 4, 4.0, 0.0)
    x, c = torch.randn(2, 5, 32), torch.randn(2, 32)
    pad = torch.zeros(2, 5, dtype=torch.bool)
    assert torch.equal(blk(x, c, pad), x)


def test_the_model_fits_three_recorded_demos_to_every_decision(beam_demos):
    b = three_demo_batch(beam_demos)
    cfg = TrainConfig(task=str(BEAM), epochs=150, val_episodes=0, threads=1)
    model, _ = fit(cfg, b, len(beam_demos.vocab.skills))
    assert len(b) >= 24
    assert evaluate(model, b, mask=True)["accuracy"] == 1.0


def test_training_is_deterministic(beam_demos):
    b = three_demo_batch(beam_demos)
    cfg = TrainConfig(task=str(BEAM), epochs=3, preset="tiny", threads=1)
    m1, _ = fit(cfg, b, 3)
    m2, _ = fit(cfg, b, 3)
    for (k, v1), v2 in zip(m1.state_dict().items(), m2.state_dict().values()):
        assert torch.equal(v1, v2), k


def test_the_mask_leaves_only_feasible_offered_options(beam_demos):
    b = three_demo_batch(beam_demos).subset(torch.arange(4))
    model = ArbiterDiT(_model_config(TrainConfig(preset="tiny"), 3)).eval()
    with torch.no_grad():
        z_on, _ = model.logits(b.part, b.glob, b.hist, b.hist_pad, b.offered, b.feasible, True)
        z_off, _ = model.logits(b.part, b.glob, b.hist, b.hist_pad, b.offered, b.feasible, False)
    assert torch.equal(torch.isfinite(z_on), b.offered & b.feasible)
    assert torch.equal(torch.isfinite(z_off), b.offered)
    assert (b.offered & ~b.feasible).any()  # the data do offer infeasible options


def _observation(task, held=None, trigger="start"):
    parts = {p: Pose((0.45 + 0.05 * i, -0.25, 0.03)) for i, p in enumerate(task.order)}
    return Observation(0, 0.0, Pose((0.3, 0.0, 0.4), (1.0, 0.0, 0.0, 0.0)), 0.08, np.zeros(6),
                       held, frozenset(), MappingProxyType(parts), trigger, "",
                       MappingProxyType({p: Pose((0.1, 0.0, 0.1)) for p in parts}))


def _options(task):
    out = []
    for skill in ("GRASP", "INSERT", "PLACE"):
        for p in task.order:
            feasible = skill == "GRASP" and p.startswith("leg")
            out.append(Option(f"{skill}({p})", skill, 0, skill, MappingProxyType({"part": p}),
                              MappingProxyType({}), feasible))
    return out


@pytest.fixture(scope="module")
def trained(tmp_path_factory, beam_demos):
    out = tmp_path_factory.mktemp("ck") / "beam.pt"
    cfg = TrainConfig(task=str(BEAM), epochs=40, demos=4, val_episodes=1, refit_all=False,
                      threads=1)
    sidecar = train_arbiter([DEMOS], out, cfg, command="test")
    return out, sidecar


def test_training_writes_a_checkpoint_and_a_sidecar_that_records_how(trained):
    out, sidecar = trained
    assert out.is_file() and out.with_suffix(".json").is_file()
    assert sidecar["seed"] == 0 and sidecar["data"][0]["sha256"]
    assert len(sidecar["episodes_used"]) == 4 and len(sidecar["validation_episodes"]) == 1
    assert 0.0 <= sidecar["metrics"]["val"]["accuracy"] <= 1.0
    loaded = load_checkpoint(out)
    assert loaded.task == "beam" and loaded.vocab.skills == ("GRASP", "INSERT", "PLACE")


def test_the_policy_chooses_a_feasible_option_and_scores_every_offered_one(trained):
    task = load_task(BEAM)
    pol = make_policy("dit", type("C", (), {"task": task})(), seed=1,
                      checkpoint=str(trained[0]))
    assert isinstance(pol, DiTPolicy)
    opts = _options(task)
    d = pol.decide(_observation(task), opts, ())
    assert d.choice in {o.key for o in opts if o.feasible}
    assert set(d.scores) == {o.key for o in opts}
    assert sum(d.scores.values()) == pytest.approx(1.0, abs=1e-4)
    assert all(d.scores[o.key] == 0.0 for o in opts if not o.feasible)
    assert d.info["latency_ms"] > 0
    assert pol.decide(_observation(task), opts, ()).choice == d.choice  # deterministic


def test_without_the_mask_infeasible_options_get_scores(trained):
    task = load_task(BEAM)
    pol = DiTPolicy.from_options(PolicyInputs(task, 0), checkpoint=str(trained[0]), mask=False)
    d = pol.decide(_observation(task), _options(task), ())
    assert any(d.scores[o.key] > 0 for o in _options(task) if not o.feasible)


def test_the_diffusion_head_samples_parameters_by_ddim(beam_demos, tmp_path):
    b = three_demo_batch(beam_demos)
    has = b.params_mask.any(1)
    if not has.any():  # the clean demos have no PLACE: give one decision parameters
        b.params[0, :5] = torch.tensor([0.5, -0.2, 0.03, 1.0, 0.0])
        b.params_mask[0, :5] = 1.0
    cfg = TrainConfig(task=str(BEAM), epochs=3, head="diffusion", sample_steps=4, threads=1,
                      preset="tiny")
    model, _ = fit(cfg, b, 3)
    path = tmp_path / "diff.pt"
    save_checkpoint(path, model, beam_demos.vocab, "beam", {})
    task = load_task(BEAM)
    pol = DiTPolicy.from_options(PolicyInputs(task, 0), checkpoint=str(path))
    x = pol._sample({"part": b.part[:1], "glob": b.glob[:1], "hist": b.hist[:1],
                     "hist_pad": b.hist_pad[:1]}, torch.tensor([2]), torch.tensor([0]))
    assert x.shape == (1, model.cfg.param_dim) and torch.isfinite(x).all()


# --- refusals -----------------------------------------------------------------------------------
def test_a_missing_checkpoint_is_refused_with_its_name(tmp_path):
    with pytest.raises(PolicyError, match="nope.pt: DiT checkpoint not found"):
        DiTPolicy.from_options(PolicyInputs(load_task(BEAM)), checkpoint=str(tmp_path / "nope.pt"))


def test_a_corrupt_checkpoint_is_refused_with_its_name(tmp_path):
    p = tmp_path / "bad.pt"
    p.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(CheckpointError, match="bad.pt: not a readable DiT checkpoint"):
        load_checkpoint(p)
    torch.save({"format": "something/else"}, p)
    with pytest.raises(CheckpointError, match="format 'something/else'"):
        load_checkpoint(p)


def test_options_the_model_was_not_trained_on_are_refused_or_never_chosen(trained):
    """A tree that offers a primitive the checkpoint never scored (the FMB tree's PLACE
    recovery, added after its arbiter was trained): refused by default, or with
    ``unknown_options: ignore`` scored 0 and never chosen."""
    task = load_task(BEAM)
    extra = [Option(f"REORIENT({p})", "REORIENT", 0, "REORIENT", MappingProxyType({"part": p}),
                    MappingProxyType({}), True) for p in task.order]
    opts = _options(task) + extra
    with pytest.raises(PolicyError, match="the tree offers REORIENT too"):
        DiTPolicy.from_options(PolicyInputs(task), checkpoint=str(trained[0])).decide(
            _observation(task), opts, ())
    pol = DiTPolicy.from_options(PolicyInputs(task), checkpoint=str(trained[0]),
                                 unknown_options="ignore")
    d = pol.decide(_observation(task), opts, ())
    assert d.choice in {o.key for o in _options(task) if o.feasible}
    assert set(d.scores) == {o.key for o in opts} and all(d.scores[o.key] == 0.0 for o in extra)
    with pytest.raises(PolicyError, match="unknown_options must be"):
        DiTPolicy.from_options(PolicyInputs(task), checkpoint=str(trained[0]),
                               unknown_options="maybe")


def test_when_only_an_option_new_to_the_model_is_feasible_the_policy_takes_it(trained):
    """The FMB case: the checkpoint never saw PLACE; a retry limit (or the hand state) leaves
    it the only feasible option: the policy does not fall back to one the tree refused."""
    task = load_task(BEAM)
    known = [dataclasses.replace(o, feasible=False) for o in _options(task)]
    new = Option("REORIENT(leg_1)", "REORIENT", 3, "REORIENT", MappingProxyType({"part": "leg_1"}),
                 MappingProxyType({}), True)
    pol = DiTPolicy.from_options(PolicyInputs(task), checkpoint=str(trained[0]),
                                 unknown_options="ignore")
    d = pol.decide(_observation(task), known + [new], ())
    assert d.choice == "REORIENT(leg_1)" and d.info["fallback"] == "unknown_feasible"
    assert d.info["model_choice"] in {o.key for o in known}
    # with a feasible option it knows, the model chooses, as before
    d = pol.decide(_observation(task), _options(task) + [new], ())
    assert d.choice in {o.key for o in _options(task) if o.feasible} and "fallback" not in d.info


def test_a_checkpoint_of_another_task_is_refused_unless_allowed(trained):
    stool = load_task(REPO / "tasks" / "stool.yaml")
    with pytest.raises(PolicyError, match="trained on task 'beam', not 'stool'"):
        DiTPolicy.from_options(PolicyInputs(stool), checkpoint=str(trained[0]))
    pol = DiTPolicy.from_options(PolicyInputs(stool), checkpoint=str(trained[0]),
                                 allow_other_task=True)
    assert pol.vocab.n_parts == len(stool.order)


def test_demo_files_that_are_not_ours_are_refused(tmp_path):
    with pytest.raises(DemoFileError, match="x.hdf5: demonstration file not found"):
        read_demos(tmp_path / "x.hdf5")
    p = tmp_path / "y.hdf5"
    p.write_text("not hdf5")
    with pytest.raises(DemoFileError, match="y.hdf5: not an HDF5 file"):
        read_demos(p)
    import h5py

    with h5py.File(tmp_path / "z.hdf5", "w") as f:
        f.create_group("data")
    with pytest.raises(DemoFileError, match="not an ARCH-BT demonstration file"):
        read_demos(tmp_path / "z.hdf5")


def test_a_bad_training_config_names_the_file_and_key(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("epochs: many\nhead: transformer\nlearning_rate: 1\n")
    with pytest.raises(ConfigError) as e:
        load_config(p, [])
    msg = str(e.value)
    assert "learning_rate" in msg and str(p) in msg
    p.write_text("epochs: many\nhead: transformer\n")
    with pytest.raises(ConfigError) as e:
        load_config(p, [])
    assert "epochs" in str(e.value) and "head" in str(e.value)
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        load_config(None, ["nonsense"])
    assert load_config(None, ["epochs=7", "head=diffusion"]).epochs == 7


def test_shipped_demo_file_is_documented_layout():
    ds = read_demos(DEMOS)
    e = ds.episodes[0]
    assert ds.attrs["schema"] == "arch-bt/demo/1"
    assert e.actions.shape == (len(e), 2) and e.params.shape[0] == len(e)
    assert e.lowdim["joint_cmd"].shape[0] == e.lowdim["t"].shape[0] > 0
    assert Path(ds.path).stat().st_size < 20e6
