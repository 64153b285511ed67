"""The `bin` tokenizer kind: per-dim uniform bins (RT-2 / the paper's Bin baseline) under the same AR policy.

Exact claims: an in-range action decodes within half a bin ((hi - lo) / (2 K), raw units), out-of-range
values clip to the end bins, the range is the dataset's 1st..99th percentiles (or min..max), the artifact
records its kind and reloads with the same labels and fingerprint (which covers the range), an
artifact whose config.json has other fields than this version's is refused naming them, bad inputs are
refused naming the field, and `lerobot-train --policy.type=baat` trains on bin tokens, saves, reloads and acts.
"""

import hashlib
import json
import re

import draccus
import numpy as np
import pytest
import torch
from baat_testing import tiny_tokenizer_config
from policy_testing import (
    batches,
    build,
    lerobot_train_on_tokenizer,
    make_optim,
    reload_and_act,
    tiny_policy_config,
    train_steps,
)

import lerobot_baat  # noqa: F401  (registers the tokenizer kinds and the policy)
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
from lerobot_baat.tokenizer.base import ActionTokenizer, make_tokenizer
from lerobot_baat.tokenizer.bin_tokenizer import BinTokenizer
from lerobot_baat.tokenizer.chunks import load_episode_actions, split_episodes
from lerobot_baat.tokenizer.base import read_tokenizer_config
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, BinTokenizerConfig
from lerobot_baat.tokenizer.train import (
    TokenizerDatasetConfig,
    TrainTokenizerConfig,
    build_tokenizer,
    train_tokenizer,
)

H, D = 8, 4
LOW = torch.tensor([-2.0, 0.0, 10.0, -0.5])
HIGH = torch.tensor([3.0, 0.1, 30.0, 0.5])


def bin_config(**overrides) -> BinTokenizerConfig:
    return BinTokenizerConfig(**{"horizon": H, "action_dim": D, **overrides})


def ranged_tokenizer(num_bins=256) -> BinTokenizer:
    """Bins over exactly [LOW, HIGH] per dim."""
    return make_tokenizer(bin_config(num_bins=num_bins), (HIGH + LOW) / 2, (HIGH - LOW) / 2)


def uniform_chunks(n, low=LOW, high=HIGH, seed=0):
    g = torch.Generator().manual_seed(seed)
    return low + (high - low) * torch.rand(n, H, D, generator=g)


# ---------------------------------------------------------------- the quantizer
@pytest.mark.parametrize("num_bins", [2, 7, 256])
def test_round_trip_within_half_a_bin_on_in_range_data(num_bins):
    tok = ranged_tokenizer(num_bins)
    a = torch.cat([uniform_chunks(256), LOW.expand(1, H, D), HIGH.expand(1, H, D)])  # the range's ends too
    labels = tok.encode(a)
    assert labels.shape == (len(a), H, D) and labels.dtype == torch.int64
    err = (tok.decode(labels) - a).abs()  # (N, H, D) raw units
    half_bin = (HIGH - LOW) / (2 * num_bins)  # (D,)
    assert (err <= half_bin * (1 + 1e-5) + 1e-6).all()  # float32 rounding only
    assert (err.amax(dim=(0, 1)) >= 0.9 * half_bin).all()  # and the bound is tight: this is the bin width
    # Every bin's centre encodes back to its bin (no off-by-one between edges and centres).
    every = torch.arange(num_bins).repeat_interleave(D).reshape(-1, 1, D)[: num_bins].expand(-1, H, D)
    assert torch.equal(tok.encode(tok.decode(every)), every)
    # Bin k's centre is lo + (k + 1/2) (hi - lo) / K.
    centres = tok.decode(every)[:, 0]  # (K, D)
    expected = LOW + (torch.arange(num_bins)[:, None] + 0.5) * (HIGH - LOW) / num_bins
    torch.testing.assert_close(centres, expected, rtol=0, atol=1e-5)


def test_out_of_range_values_clip_to_the_end_bins():
    tok = ranged_tokenizer(16)
    below = LOW - torch.tensor([1.0, 5.0, 100.0, 1e-3])
    above = HIGH + torch.tensor([1e-3, 5.0, 100.0, 1.0])
    a = torch.stack([below.expand(H, D), above.expand(H, D)])  # (2, H, D)
    labels = tok.encode(a)
    assert (labels[0] == 0).all() and (labels[1] == 15).all()
    half_bin = (HIGH - LOW) / 32
    recon = tok.decode(labels)
    torch.testing.assert_close(recon[0], (LOW + half_bin).expand(H, D), rtol=0, atol=1e-5)
    torch.testing.assert_close(recon[1], (HIGH - half_bin).expand(H, D), rtol=0, atol=1e-5)


@pytest.mark.parametrize(("mode", "q"), [("QUANTILES", (0.01, 0.99)), ("MIN_MAX", (0.0, 1.0))])
def test_range_is_fitted_on_the_actions(mode, q, tmp_path):
    rng = np.random.default_rng(0)
    actions = (rng.standard_normal((5000, D)) * [1.0, 0.1, 5.0, 2.0] + [0.0, 1.0, -3.0, 7.0]).astype(np.float32)
    tok = build_tokenizer(BinTokenizerConfig(horizon=H, normalization=mode), actions)
    assert isinstance(tok, BinTokenizer) and tok.config.action_dim == D and tok.config.levels == (256,) * D
    lo, hi = np.quantile(actions.astype(np.float64), q, axis=0)
    np.testing.assert_allclose(tok.action_loc.numpy() - tok.action_scale.numpy(), lo, rtol=0, atol=1e-5)
    np.testing.assert_allclose(tok.action_loc.numpy() + tok.action_scale.numpy(), hi, rtol=0, atol=1e-5)
    tok.save_pretrained(tmp_path / "t")
    norm = json.loads((tmp_path / "t" / "normalization.json").read_text())
    assert norm["mode"] == mode
    np.testing.assert_allclose(norm["low"], lo, rtol=0, atol=1e-5)
    np.testing.assert_allclose(norm["high"], hi, rtol=0, atol=1e-5)


# ---------------------------------------------------------------- the artifact
def test_save_load_preserves_labels_fingerprint_and_records_kind(tmp_path):
    tok = ranged_tokenizer(32)
    tok.metrics = {"recon_mse_normalized": 0.5}
    tok.save_pretrained(tmp_path / "t")
    meta = json.loads((tmp_path / "t" / "config.json").read_text())
    assert meta["type"] == "baat_tokenizer"
    assert meta["config"]["type"] == "bin" and meta["config"]["num_bins"] == 32
    assert set(meta["config"]) == {"type", "horizon", "action_dim", "normalization", "normalization_eps", "num_bins"}
    again = ActionTokenizer.from_pretrained(tmp_path / "t")
    assert isinstance(again, BinTokenizer) and again.metrics == tok.metrics
    a = uniform_chunks(32, low=LOW - 1, high=HIGH + 1, seed=3)
    assert torch.equal(again.encode(a), tok.encode(a))
    assert torch.equal(again.decode(tok.encode(a)), tok.decode(tok.encode(a)))
    assert again.fingerprint() == tok.fingerprint()
    assert f"fingerprint `{tok.fingerprint()}`" in (tmp_path / "t" / "README.md").read_text()
    # The type's own class loads it too; another type's refuses, naming both types.
    assert isinstance(BinTokenizer.from_pretrained(tmp_path / "t"), BinTokenizer)
    with pytest.raises(ValueError, match="type 'bin', not one BAATTokenizer loads \\('baat'\\)"):
        BAATTokenizer.from_pretrained(tmp_path / "t")


def test_fingerprint_covers_the_range_and_the_bins():
    tok = ranged_tokenizer(32)
    moved = ranged_tokenizer(32)
    moved.set_normalization(moved.action_loc, moved.action_scale * 1.01)
    assert moved.fingerprint() != tok.fingerprint()
    assert ranged_tokenizer(64).fingerprint() != tok.fingerprint()
    other_range = make_tokenizer(bin_config(num_bins=32, normalization="MIN_MAX"), tok.action_loc, tok.action_scale)
    assert other_range.fingerprint() != tok.fingerprint()


def test_fingerprint_hashes_the_config_as_it_is_and_the_weights():
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=D))
    h = hashlib.sha256(json.dumps(tok.config.to_dict(), sort_keys=True, default=list).encode())
    for name, tensor in sorted(tok.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.contiguous().numpy().tobytes())
    assert tok.fingerprint() == h.hexdigest()[:16]


def test_artifact_of_another_config_layout_is_refused_naming_the_fields(tmp_path):
    """A config.json written by another version is refused, naming the file and what differs, by the loader and
    by the config reader: an older format (no config type, the previous normalization names), or this format
    with fields since removed or not yet there."""
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=D))
    tok.save_pretrained(tmp_path / "t")
    path = tmp_path / "t" / "config.json"
    old = tok.config.to_dict()
    del old["type"]
    path.write_text(json.dumps({"type": "baat_tokenizer", "format_version": 1, "config": old}, indent=2))
    message = re.escape(f"{path} was written by another version of lerobot-baat: format_version 1 (this version "
                        "reads 2") + ".*config type None"
    for read in (ActionTokenizer.from_pretrained, read_tokenizer_config):
        with pytest.raises(ValueError, match=message):
            read(str(tmp_path / "t"))
    config = tok.config.to_dict()
    config["history_noise"] = None
    del config["rec_loss"]
    path.write_text(json.dumps({"type": "baat_tokenizer", "format_version": 2, "config": config}, indent=2))
    message = re.escape(f"{path} was written by another version of BAATTokenizerConfig: unknown fields "
                        "['history_noise'], missing fields ['rec_loss']")
    for read in (ActionTokenizer.from_pretrained, read_tokenizer_config):
        with pytest.raises(ValueError, match=message):
            read(str(tmp_path / "t"))
    # Missing fields alone are refused too (they are not filled in with today's defaults).
    del config["history_noise"]
    path.write_text(json.dumps({"type": "baat_tokenizer", "format_version": 2, "config": config}, indent=2))
    with pytest.raises(ValueError, match=re.escape("unknown fields [], missing fields ['rec_loss']")):
        ActionTokenizer.from_pretrained(tmp_path / "t")


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"num_bins": 1}, r"BinTokenizerConfig.num_bins must be an integer >= 2, got 1"),
        ({"normalization": "MEAN_STD"}, r"BinTokenizerConfig.normalization must be one of \['QUANTILES', 'MIN_MAX'\], got 'MEAN_STD'"),
        ({"normalization": "q01_q99"}, r"BinTokenizerConfig.normalization must be one of \['QUANTILES', 'MIN_MAX'\], got 'q01_q99'"),
        ({"horizon": 1}, r"BinTokenizerConfig.horizon must be an integer >= 2, got 1"),
    ],
)
def test_bad_config_is_refused_naming_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        bin_config(**overrides)


def test_bad_tensors_are_refused_naming_the_field():
    tok = ranged_tokenizer(16)
    with pytest.raises(ValueError, match=r"actions must have shape \(B, H=8, D=4\) .*got \(2, 8, 3\)"):
        tok.encode(torch.zeros(2, H, 3))
    with pytest.raises(ValueError, match="NaN or inf"):
        tok.encode(torch.full((1, H, D), float("inf")))
    labels = tok.encode(torch.zeros(2, H, D))
    labels[1, 3, 2] = 16
    with pytest.raises(ValueError, match=r"action dim 2: expected values in \[0, num_bins=16\), got min=\d+ max=16"):
        tok.decode(labels)
    labels[1, 3, 2] = -1
    with pytest.raises(ValueError, match=r"action dim 2: expected values in \[0, num_bins=16\), got min=-1"):
        tok.decode(labels)
    with pytest.raises(ValueError, match="integer tensor"):
        tok.decode(labels.float().clamp(min=0))
    with pytest.raises(ValueError, match=r"labels must have shape \(B, L, M\)=\(B, 8, 4\), got \(2, 4, 4\)"):
        tok.decode(labels[:, :4].clamp(min=0))
    with pytest.raises(ValueError, match=r"history must have shape \(B=2, D=4\), got \(2, 3\)"):
        tok.decode(labels.clamp(min=0), torch.zeros(2, 3))
    with pytest.raises(ValueError, match="needs config.action_dim"):
        BinTokenizer(BinTokenizerConfig(horizon=H))
    with pytest.raises(ValueError, match=r"BinTokenizer takes a BinTokenizerConfig, got a BAATTokenizerConfig \(type 'baat'\)"):
        BinTokenizer(tiny_tokenizer_config(action_dim=D))


def test_history_is_accepted_and_unused():
    tok = ranged_tokenizer(16)
    labels = tok.encode(uniform_chunks(3))
    out = tok.decode(labels)
    assert torch.equal(tok.decode(labels, torch.randn(3, D), history_mask=torch.tensor([True, False, True])), out)
    assert torch.equal(tok.decode_coords(tok.labels_to_coords(labels), torch.randn(3, D), num_steps=7), out)


# ---------------------------------------------------------------- lerobot-baat-train-tokenizer
@pytest.fixture(scope="module")
def fitted(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("bin") / "fit"
    repo_id, root = tiny_dataset
    cfg = draccus.parse(TrainTokenizerConfig, args=[
        f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--output_dir={out}", "--tokenizer.type=bin",
        f"--tokenizer.horizon={H}", "--tokenizer.num_bins=64", "--eval_fraction=0.2", "--device=cpu", "--seed=0",
    ])
    return train_tokenizer(cfg), out


def test_train_tokenizer_fits_bins_without_steps_and_reports_metrics(tiny_dataset, fitted):
    tok, out = fitted
    assert isinstance(tok, BinTokenizer) and list(tok.parameters()) == []
    assert not (out / "checkpoints").exists()  # nothing to checkpoint: no gradient step
    metrics = json.loads((out / "tokenizer" / "metrics.json").read_text())
    assert metrics["train_steps"] == 0 and metrics["evaluated_on"] == "held-out episodes"
    assert 0 < metrics["recon_mse_normalized"] < 1e-3  # 64 bins over ~[-1, 1]: (2/64)^2/12 = 8e-5 in range
    assert len(metrics["code_usage"]["usage"]) == D and "boundary_jump_p95" in metrics["boundary"]
    saved = ActionTokenizer.from_pretrained(out / "tokenizer")
    assert saved.fingerprint() == tok.fingerprint()
    assert json.loads((out / "train_config.json").read_text())["tokenizer"]["type"] == "bin"
    # The range is the 1st..99th percentiles of the training episodes' actions.
    data = load_episode_actions(*tiny_dataset)
    train_eps, _ = split_episodes(sorted(set(data.episode_index.tolist())), 0.2, 0)
    lo, hi = np.quantile(data.actions[np.isin(data.episode_index, train_eps)].astype(np.float64), [0.01, 0.99], axis=0)
    np.testing.assert_allclose((tok.action_loc - tok.action_scale).numpy(), lo, rtol=0, atol=1e-5)
    np.testing.assert_allclose((tok.action_loc + tok.action_scale).numpy(), hi, rtol=0, atol=1e-5)


def test_train_tokenizer_refuses_to_resume_a_bin_fit(tmp_path):
    with pytest.raises(ValueError, match="--resume=true: a tokenizer of type 'bin' is fitted in one pass"):
        TrainTokenizerConfig(dataset=TokenizerDatasetConfig(repo_id="x"), output_dir=str(tmp_path),
                             tokenizer=BinTokenizerConfig(), resume=True)


# ---------------------------------------------------------------- the AR policy on bin tokens
def test_policy_fits_bins_from_dataset_stats_and_trains_from_the_first_step(tiny_dataset):
    """No tokenizer_path: a bin policy takes its range from the dataset's q01/q99 stats, has no stage 1,
    labels its batches from the offline table and acts."""
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets import LeRobotDatasetMetadata

    parsed = draccus.parse(TrainPipelineConfig, args=["--dataset.repo_id=x", "--policy.type=baat",
                                                      "--policy.tokenizer.type=bin", "--policy.tokenizer.horizon=24"])
    assert parsed.policy.tokenizer.type == "bin" and parsed.policy.tokenizer.num_slots == 24
    assert not parsed.policy.trains_tokenizer
    cfg = tiny_policy_config(tokenizer=BinTokenizerConfig(horizon=H, num_bins=32), tokenizer_steps=0)
    assert not cfg.trains_tokenizer and cfg.get_scheduler_preset().tokenizer_steps == 0
    policy, pre, post, ds = build(tiny_dataset, cfg)
    assert isinstance(policy.tokenizer, BinTokenizer)
    assert policy.model.ar.levels == (32,) * D and policy.model.ar.num_slots == H
    stats = LeRobotDatasetMetadata(tiny_dataset[0], root=tiny_dataset[1]).stats["action"]
    lo, hi = (torch.as_tensor(stats[k], dtype=torch.float32) for k in ("q01", "q99"))
    torch.testing.assert_close(policy.tokenizer.action_loc - policy.tokenizer.action_scale, lo, rtol=0, atol=1e-5)
    torch.testing.assert_close(policy.tokenizer.action_loc + policy.tokenizer.action_scale, hi, rtol=0, atol=1e-5)
    optimizer, scheduler = make_optim(policy, 6)
    it = batches(ds, 16)
    out = train_steps(policy, pre, optimizer, scheduler, it, 6)
    assert out["stage"] == 2 and np.isfinite(out["ar_loss"])
    assert policy.labeler.num_lookups >= 5 and policy.labeler.num_encoded <= 1  # the table after the first step
    batch = pre(next(it))
    assert torch.equal(policy.labeler.labels(batch["action"][:, 1:], batch["index"]), policy.tokenizer.encode(batch["action"][:, 1:]))
    policy.eval()
    policy.reset()
    obs = {"observation.state": torch.randn(2, 4), "observation.environment_state": torch.randn(2, 6), "task": ["a", "b"]}
    assert policy.select_action(pre(obs)).shape == (2, D)
    chunk = policy.predict_action_chunk(pre(obs))
    assert chunk.shape == (2, H, D) and (chunk >= lo - 1e-5).all() and (chunk <= hi + 1e-5).all()


def test_bin_policy_without_statistics_takes_them_from_the_first_batch():
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    cfg = tiny_policy_config(
        tokenizer=BinTokenizerConfig(horizon=H, num_bins=32, normalization="MIN_MAX"), use_task=False,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (4,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (D,))},
    )
    policy = BAATPolicy(cfg)
    assert not policy.has_action_statistics
    g = torch.Generator().manual_seed(0)
    batch = {"observation.state": torch.randn(16, 4, generator=g), "action": 5 + 3 * torch.randn(16, 1 + H, D, generator=g)}
    loss, out = policy.forward(batch)
    assert out["stage"] == 2 and torch.isfinite(loss)
    a = batch["action"].reshape(-1, D)
    torch.testing.assert_close(policy.tokenizer.action_loc - policy.tokenizer.action_scale, a.min(0).values, rtol=0, atol=1e-5)
    torch.testing.assert_close(policy.tokenizer.action_loc + policy.tokenizer.action_scale, a.max(0).values, rtol=0, atol=1e-5)


def test_lerobot_train_on_bin_tokens_saves_reloads_and_predicts(tiny_dataset, fitted, tmp_path):
    tok, fit_out = fitted
    model = lerobot_train_on_tokenizer(fit_out / "tokenizer", tiny_dataset, tmp_path / "train", "bin")
    policy, chunk = reload_and_act(model, H, D)
    assert isinstance(policy.tokenizer, BinTokenizer) and policy.tokenizer.fingerprint() == tok.fingerprint()
    lo, hi = tok.action_loc - tok.action_scale, tok.action_loc + tok.action_scale
    assert (chunk >= lo - 1e-5).all() and (chunk <= hi + 1e-5).all()  # bin centres lie inside the range


# ---------------------------------------------------------------- scripts/compare_metaworld.py: the baat_bin row
def test_compare_harness_baat_bin_row_is_baat_on_a_fitted_bin_tokenizer(tmp_path):
    import importlib
    import shlex

    from baat_testing import record_reach_demos

    compare = importlib.import_module("lerobot_baat.benchmark.compare")
    from lerobot_baat.benchmark.compare.settings import DEFAULT_METHODS, PIXEL_DEFAULT_METHODS

    assert "baat_bin" not in DEFAULT_METHODS + PIXEL_DEFAULT_METHODS  # opt-in: run when named
    demos = record_reach_demos(tmp_path / "demos", "local/cmp")
    out = tmp_path / "dry"
    assert compare.main(["--dataset-root", str(demos), "--repo-id", "local/cmp", "--tasks", "reach-v3", "--out", str(out),
                         "--preset", "smoke", "--dry-run", "--methods", "baat,baat_bin", "--tokenizer-steps", "5"]) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    tok = {m: next(c for c in cmds if c[0].endswith("lerobot-baat-train-tokenizer") and f"/runs/{m}/" in " ".join(c))
           for m in ("baat", "baat_bin")}
    assert "--tokenizer.type=bin" in tok["baat_bin"] and "--tokenizer.type=bin" not in tok["baat"]
    assert not any(a.startswith(("--config_path", "--steps", "--tokenizer.align_weight")) for a in tok["baat_bin"])
    train = {m: next(c for c in cmds if c[0].endswith("lerobot-train") and f"--job_name={m}_s1000" in c)
             for m in ("baat", "baat_bin")}
    assert f"--policy.tokenizer_path={out}/runs/baat_bin/seed1000/tokenizer/tokenizer" in train["baat_bin"]
    # Apart from its tokenizer and its own folders, the row is baat's recipe, flag for flag.
    differ = {a.split("=")[0] for a in set(train["baat"]) ^ set(train["baat_bin"])}
    assert differ == {"--policy.tokenizer_path", "--policy.token_cache_dir", "--output_dir", "--job_name"}, differ


def test_help_documents_the_kind_fields(capsys):
    with pytest.raises(SystemExit) as exit_info:  # argparse %-formats every help text: a bare '%' crashes it
        draccus.parse(TrainTokenizerConfig, args=["--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--tokenizer.type" in text and "--tokenizer.num_bins" in text and "Which type of TokenizerConfig" in text


def test_tokenizer_path_of_a_bin_artifact_decides_the_kind(fitted, tmp_path):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    path = str(fitted[1] / "tokenizer")
    cfg = BAATConfig(tokenizer_path=path, n_action_steps=6)  # the nested config is the default baat one
    assert cfg.tokenizer.type == "baat"  # construction reads nothing; first use does
    cfg.resolve_tokenizer()
    assert cfg.tokenizer.type == "bin" and cfg.tokenizer.num_bins == 64 and not cfg.trains_tokenizer
    assert BAATConfig(tokenizer=BinTokenizerConfig(num_bins=64), tokenizer_path=path,
                      n_action_steps=6).resolve_tokenizer().horizon == H
    with pytest.raises(ValueError, match="tokenizer.num_bins: given 32, tokenizer has 64"):
        BAATConfig(tokenizer=BinTokenizerConfig(num_bins=32), tokenizer_path=path,
                   n_action_steps=6).resolve_tokenizer()
    baat_dir = tmp_path / "baat"
    BAATTokenizer(tiny_tokenizer_config(action_dim=D)).save_pretrained(baat_dir)
    with pytest.raises(ValueError, match="tokenizer.type: given 'bin', tokenizer has 'baat'"):
        BAATConfig(tokenizer=BinTokenizerConfig(), tokenizer_path=str(baat_dir),
                   n_action_steps=6).resolve_tokenizer()
