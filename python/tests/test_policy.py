"""ganglion.Policy against what eval records, and its errors."""

from __future__ import annotations

import glob

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import ganglion
from conftest import last_json, run_learner


def test_actions_equal_evals_recorded_actions(trained):
    ck, ev = trained
    pol = ganglion.Policy.load(ck)
    obs, acts = [], []
    for f in glob.glob(f"{ev}/**/*.mcap", recursive=True):
        with open(f, "rb") as fh:
            for _, _, _, m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/step"]):
                obs.append(np.asarray(m.obs, np.float32))
                acts.append(np.asarray(m.action, np.float32))
    assert len(obs) == 300
    obs, acts = np.array(obs), np.array(acts)
    assert np.max(np.abs(pol.act(obs) - acts)) <= 1e-6
    # One row at a time gives the same bits as the batch (inference runs in fixed chunks).
    assert np.array_equal(pol.act(obs[5]), pol.act(obs)[5])


def test_describe_gives_the_parameter_counts_describe_prints(trained):
    ck, _ = trained
    d = ganglion.Policy.load(ck).describe()
    assert (d["env"], d["obs"], d["policy"], d["feature_dim"]) == ("pr2", "jacobian", "individual", 4)
    rust = last_json(run_learner("describe", "--env", "pr2", "--policy", "individual", "--feature-dim", "4", "--json"))
    counts = rust["params"] if "params" in rust else rust
    for key in ("total", "encoder", "propagation", "heads", "value"):
        if key in counts:
            assert d["params"][key] == counts[key], key


def test_sampling_is_seeded_and_noisy(trained):
    ck, _ = trained
    obs = np.zeros((4, 69), np.float32)
    a = ganglion.Policy.load(ck, seed=5).act(obs, deterministic=False)
    b = ganglion.Policy.load(ck, seed=5).act(obs, deterministic=False)
    mean = ganglion.Policy.load(ck).act(obs)
    assert np.array_equal(a, b) and not np.array_equal(a, mean)


def test_load_and_act_errors(tmp_path, trained):
    with pytest.raises(FileNotFoundError, match="missing.safetensors"):
        ganglion.Policy.load(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ganglion.CheckpointError, match="junk.safetensors"):
        ganglion.Policy.load(junk)
    pol = ganglion.Policy.load(trained[0])
    with pytest.raises(ValueError, match=r"expected \(B, 69\)"):
        pol.act(np.zeros((2, 5), np.float32))
    with pytest.raises(ValueError, match="not a finite number"):
        pol.act(np.full(69, np.nan, np.float32))
