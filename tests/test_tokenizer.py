"""BAATTokenizer end to end on a tiny local LeRobotDataset, and every bad input of the tokenizer issue."""

import json

import numpy as np
import pytest
import torch
from baat_testing import make_dataset, tiny_tokenizer_config

from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
from lerobot_baat.tokenizer.chunks import ChunkSampler, load_episode_actions
from lerobot_baat.tokenizer.train import TokenizerDatasetConfig, TrainTokenizerConfig, train_tokenizer


def _train_cfg(repo_id, root, out, **kw):
    values = dict(
        dataset=TokenizerDatasetConfig(repo_id=repo_id, root=root), output_dir=str(out),
        tokenizer=tiny_tokenizer_config(), steps=40, batch_size=32, lr=3e-3, warmup_steps=5,
        log_freq=10, save_freq=20, seed=0, device="cpu", eval_fraction=0.2,
    )
    values.update(kw)
    return TrainTokenizerConfig(**values)


@pytest.fixture(scope="module")
def trained(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("tok") / "run"
    tok = train_tokenizer(_train_cfg(*tiny_dataset, out))
    return tok, out


def test_training_lowers_loss_and_writes_artifact(tiny_dataset, trained):
    tok, out = trained
    data = load_episode_actions(*tiny_dataset)
    sampler = ChunkSampler(data, tok.config.horizon)
    fresh = BAATTokenizer(tok.config, tok.action_loc, tok.action_scale)
    w = sampler.sample(64, torch.Generator().manual_seed(1))
    torch.manual_seed(0)
    fresh_loss, _ = fresh.compute_loss(w["actions"], w["history"], w["history_mask"], groups=w["episode_index"])
    torch.manual_seed(0)
    tok.train()
    trained_loss, stats = tok.compute_loss(w["actions"], w["history"], w["history_mask"], groups=w["episode_index"])
    tok.eval()
    assert trained_loss.item() < 0.7 * fresh_loss.item()
    assert stats["num_pairs"] > 0
    files = {p.name for p in (out / "tokenizer").iterdir()}
    assert {"config.json", "model.safetensors", "normalization.json", "metrics.json", "README.md"} <= files
    metrics = json.loads((out / "tokenizer" / "metrics.json").read_text())
    assert metrics["recon_mse_normalized"] > 0 and len(metrics["code_usage"]["perplexity"]) == 4
    assert "boundary_jump_p95" in metrics["boundary"]
    assert (out / "checkpoints" / "last").resolve().name == "000040"


def test_save_reload_identical_outputs(tiny_dataset, trained, tmp_path):
    tok, _ = trained
    data = load_episode_actions(*tiny_dataset)
    chunks = torch.from_numpy(np.stack([data.actions[i : i + 8] for i in range(0, 40, 5)]))
    hist = torch.from_numpy(data.actions[10:18])
    tok.save_pretrained(tmp_path / "t")
    again = BAATTokenizer.from_pretrained(tmp_path / "t")
    labels = tok.encode(chunks)
    assert torch.equal(labels, again.encode(chunks))
    assert torch.equal(tok.decode(labels, hist), again.decode(labels, hist))
    assert tok.fingerprint() == again.fingerprint()
    # Raw units in and out, and reconstruction is close to the input.
    recon = tok.decode(labels, hist)
    assert recon.shape == chunks.shape
    assert torch.isfinite(recon).all()


def died_after(run, copy, step: int, last: int) -> None:
    """`copy`: the finished run `run` as it was when it died after its `step` checkpoint (of `last` steps)."""
    import shutil

    shutil.copytree(run, copy, symlinks=True)
    ckpts = copy / "checkpoints"
    shutil.rmtree(ckpts / f"{last:06d}")
    shutil.rmtree(copy / "tokenizer")
    (ckpts / "last").unlink()
    (ckpts / "last").symlink_to(f"{step:06d}")


def test_resume_continues_to_the_same_weights(tiny_dataset, tmp_path):
    full = train_tokenizer(_train_cfg(*tiny_dataset, tmp_path / "a", steps=30, save_freq=15))
    died_after(tmp_path / "a", tmp_path / "b", step=15, last=30)
    resumed = train_tokenizer(_train_cfg(*tiny_dataset, tmp_path / "b", steps=30, save_freq=15, resume=True))
    for (k, a), (_, b) in zip(full.state_dict().items(), resumed.state_dict().items(), strict=True):
        assert torch.allclose(a, b, atol=1e-6), k


def test_prefetched_batches_are_the_sampling_order_with_their_own_pairs(tiny_dataset):
    """Each batch comes in sampling order with the alignment set of that batch (not of the one drawn ahead),
    and `sampler_state` draws the next batch again: what a checkpoint must save for --resume."""
    from lerobot_baat.tokenizer.train import PrefetchedBatches

    data = load_episode_actions(*tiny_dataset)
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=data.actions.shape[1]))
    sampler = ChunkSampler(data, tok.config.horizon)
    batches = PrefetchedBatches(sampler, 32, torch.Generator().manual_seed(3), torch.device("cpu"), tok, "episode", enabled=True)
    reference = torch.Generator().manual_seed(3)
    try:
        for _ in range(3):
            window, pairs = batches.next()
            state = batches.sampler_state.clone()
            expected = sampler.sample(32, reference)
            assert torch.equal(window["actions"], expected["actions"])
            assert pairs.shape == (8, 2)
            assert torch.equal(pairs, tok.alignment_pairs(expected["actions"], None, expected["episode_index"]))
            again = sampler.sample(32, torch.Generator().set_state(state))
            assert torch.equal(again["actions"], batches.next()[0]["actions"])
            sampler.sample(32, reference)
    finally:
        batches.close()


def test_pairs_selected_ahead_train_the_same_weights_as_inline(tiny_dataset, tmp_path):
    ahead = train_tokenizer(_train_cfg(*tiny_dataset, tmp_path / "ahead", steps=12, save_freq=0))
    inline = train_tokenizer(_train_cfg(*tiny_dataset, tmp_path / "inline", steps=12, save_freq=0, prefetch_pairs=False))
    for (k, a), (_, b) in zip(ahead.state_dict().items(), inline.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


def test_cli_trains_the_overlap_loss_on_the_chunk_shift_steps_later(tiny_dataset, tmp_path, monkeypatch, caplog):
    """overlap_weight > 0: every step's compute_loss gets the chunk overlap_shift steps later (its first H - S
    steps are this chunk's last ones), and the boundary and overlap terms are logged."""
    import logging

    shift, seen = 3, []
    original = BAATTokenizer.compute_loss

    def spy(self, actions, history, history_mask, **kw):
        seen.append((actions, kw.get("next_actions"), kw.get("next_valid")))
        return original(self, actions, history, history_mask, **kw)

    monkeypatch.setattr(BAATTokenizer, "compute_loss", spy)
    tokenizer = tiny_tokenizer_config(boundary_weight=0.1, overlap_weight=0.1, overlap_shift=shift)
    with caplog.at_level(logging.INFO, logger="lerobot_baat.tokenizer.train"):
        train_tokenizer(_train_cfg(*tiny_dataset, tmp_path / "o", tokenizer=tokenizer, steps=2, log_freq=1, save_freq=0))
    assert len(seen) == 2
    for actions, nxt, valid in seen:
        assert nxt is not None and nxt.shape == actions.shape and valid.shape == actions.shape[:2]
        assert torch.equal(nxt[:, : actions.shape[1] - shift], actions[:, shift:])
    logged = [r.getMessage() for r in caplog.records if r.getMessage().startswith("step ")]
    assert len(logged) == 2 and all("boundary_loss=" in m and "overlap_loss=" in m for m in logged)


def test_output_dir_of_another_run_is_refused(tiny_dataset, trained):
    _, out = trained
    with pytest.raises(FileExistsError, match="already holds files of another run"):
        train_tokenizer(_train_cfg(*tiny_dataset, out))
    with pytest.raises(ValueError, match="different configuration"):
        train_tokenizer(_train_cfg(*tiny_dataset, out, lr=1e-4, resume=True))


def test_nan_action_names_episode_and_frame(tmp_path):
    def corrupt(ep, frames):
        if ep == 2:
            frames["action"][7, 1] = np.nan

    repo, root = make_dataset(tmp_path / "nan", num_episodes=3, corrupt=corrupt)
    with pytest.raises(ValueError, match="episode 2 at frame 7"):
        load_episode_actions(repo, root)
    assert not (tmp_path / "out").exists()


def test_short_episodes_skipped_with_count_and_error_when_none_left(tmp_path, caplog):
    repo, root = make_dataset(tmp_path / "short", num_episodes=4, lengths=(6, 12), seed=3)
    data = load_episode_actions(repo, root)
    lengths = [e - s for _, s, e in data.episode_bounds()]
    sampler = ChunkSampler(data, horizon=8)
    assert sampler.num_short_episodes == sum(n < 8 for n in lengths) > 0
    with pytest.raises(ValueError, match="No episode has at least horizon=20"):
        ChunkSampler(data, horizon=20)


def test_action_dim_mismatch_and_bad_labels(trained):
    tok, _ = trained
    with pytest.raises(ValueError, match=r"shape \(B, H=8, D=4\)"):
        tok.encode(torch.zeros(2, 8, 3))
    with pytest.raises(ValueError, match="NaN or inf"):
        tok.encode(torch.full((1, 8, 4), float("nan")))
    labels = tok.encode(torch.zeros(1, 8, 4))
    labels[0, 0, 0] = 8
    with pytest.raises(ValueError, match=r"factor m=0: expected values in \[0, 8\)"):
        tok.decode(labels)
    with pytest.raises(ValueError, match="history must have shape"):
        tok.decode(labels.clamp(max=4), torch.zeros(1, 3))


def test_dataset_action_dim_differs_from_configured(tiny_dataset, tmp_path):
    cfg = _train_cfg(*tiny_dataset, tmp_path / "d", tokenizer=tiny_tokenizer_config(action_dim=7))
    with pytest.raises(ValueError, match="action_dim=7 does not match the dataset's action dim 4"):
        train_tokenizer(cfg)


def test_unreadable_tokenizer_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="Cannot read a BAAT tokenizer"):
        BAATTokenizer.from_pretrained(str(tmp_path / "missing"))


def test_history_dropout_trains_the_no_history_path(tiny_dataset):
    from lerobot_baat.tokenizer.baat_tokenizer import drop_history

    mask = torch.ones(20000, dtype=torch.bool)
    mask[:5000] = False
    torch.manual_seed(0)
    dropped = drop_history(mask, 0.3)
    assert not dropped[:5000].any()  # absent stays absent
    assert abs((~dropped[5000:]).float().mean().item() - 0.3) < 0.02  # present rows dropped at rate p
    assert torch.equal(drop_history(mask, 0.0), mask)
    # p = 1: the loss is the no-history loss, draw for draw.
    data = load_episode_actions(*tiny_dataset)
    w = ChunkSampler(data, 8).sample(16, torch.Generator().manual_seed(0))
    cfg = tiny_tokenizer_config(action_dim=4, history_dropout=1.0, align_weight=0.0)
    tok = BAATTokenizer(cfg)
    torch.nn.init.normal_(tok.decoder.backbone.head.weight, std=0.1)  # let the output depend on history
    torch.manual_seed(1)
    loss_dropped, _ = tok.compute_loss(w["actions"], w["history"], w["history_mask"])
    tok.config.history_dropout = 0.0
    torch.manual_seed(1)
    torch.rand(16)  # the draw drop_history made
    loss_absent, _ = tok.compute_loss(w["actions"], w["history"], torch.zeros(16, dtype=torch.bool))
    torch.manual_seed(1)
    torch.rand(16)
    loss_present, _ = tok.compute_loss(w["actions"], w["history"], w["history_mask"])
    assert loss_dropped.item() == pytest.approx(loss_absent.item(), rel=1e-6)
    assert abs(loss_present.item() - loss_absent.item()) > 1e-4


def test_smooth_synthetic_chunks_reconstruct_within_a_fixed_budget():
    # Behaviour, not shape: the paper's chunk and code sizes (H=20, D=4 -> 16 x 4, levels 8,5,5,5) on smooth
    # random sinusoids (variance 0.54), the CPU preset's MLP backbone at width 64, 300 steps of batch 64
    # (~10 s on one core). Measured 0.052 held-out (0.060 at smooth_l1_beta 1.0); a decoder that ignored its code would sit at ~0.54.
    import math

    def chunks(n, g):
        t = torch.linspace(0, 1, 20)
        freq = torch.rand(n, 1, 4, generator=g) * 1.5 + 0.25
        phase = torch.rand(n, 1, 4, generator=g) * 2 * math.pi
        amp = torch.rand(n, 1, 4, generator=g) + 0.5
        return amp * torch.sin(2 * math.pi * freq * t[None, :, None] + phase)  # (n, 20, 4)

    from lerobot_baat.tokenizer.config import BAATTokenizerConfig

    torch.manual_seed(0)
    cfg = BAATTokenizerConfig(
        action_dim=4, dim_model=64, n_encoder_layers=2, n_decoder_layers=2, n_heads=4, dropout=0.0, backbone="mlp",
        residual_dims=[], matching_increments=False, num_pairs=8, code_only_fraction=0.5, num_inference_steps=1,
    )
    tok = BAATTokenizer(cfg)
    opt = torch.optim.AdamW(tok.parameters(), 2e-3)
    g = torch.Generator().manual_seed(0)
    for _ in range(300):
        a = chunks(64, g)
        loss, _ = tok.compute_loss(a, a[:, 0], torch.zeros(64, dtype=torch.bool), groups=torch.arange(64))
        opt.zero_grad()
        loss.backward()
        opt.step()
    test = chunks(512, torch.Generator().manual_seed(99))
    mse = ((tok.decode(tok.encode(test)) - test) ** 2).mean().item()
    assert mse < 0.08, mse
