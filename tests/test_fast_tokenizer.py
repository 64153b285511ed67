"""The `fast` tokenizer kind: FAST (DCT + scale and round + BPE) under the same factorized AR policy.

Exact claims: a smooth chunk decodes to exactly idct(round(dct(x) * scale) / scale), so its MSE in
normalized units is at most 0.25 / scale^2 (and not far below it: the scale is the one configured), with
fewer tokens than H * D; labels are the BPE ids then the end token, and the AR loss trains up to the first
end token only; a label sequence that does not give H * D coefficients is counted and decoded by zero
padding / truncation of the coefficient stream; constrained AR decoding only emits decodable sequences;
the artifact records its kind, keeps the BPE as JSON (no pickle) and reloads with the same labels,
decodes and fingerprint; `lerobot-baat-train-tokenizer --tokenizer.type=fast` fits it without a
gradient step and reports tokens per chunk and malformed decodes; the AR policy trains on its labels,
acts in raw units, and `lerobot-train` saves and reloads it.
"""

import json
from pathlib import Path

import draccus
import numpy as np
import pytest
import torch
from policy_testing import (
    batches,
    build,
    lerobot_train_on_tokenizer,
    make_optim,
    reload_and_act,
    tiny_policy_config,
    train_steps,
)
from scipy.fft import dct, idct

import lerobot_baat  # noqa: F401  (registers the tokenizer kinds and the policy)
from lerobot_baat.policy.ar_transformer import FactorizedARTransformer
from lerobot_baat.tokenizer.base import ActionTokenizer
from lerobot_baat.tokenizer.bin_tokenizer import BinTokenizer
from lerobot_baat.tokenizer.chunks import load_episode_actions, split_episodes
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, BinTokenizerConfig, FastTokenizerConfig
from lerobot_baat.tokenizer.fast_tokenizer import BPE_NAME, FastTokenizer, feasibility_table
from lerobot_baat.tokenizer.train import TrainTokenizerConfig, build_tokenizer, train_tokenizer

H, D = 12, 3


def fast_config(**overrides) -> FastTokenizerConfig:
    return FastTokenizerConfig(**{"horizon": H, "action_dim": D, **overrides})


def smooth_chunks(n, seed=0, horizon=H):
    """Random low-frequency sinusoids per dim, amplitude 0.3..1 around 0.5: smooth chunks (N, H, D)."""
    r = np.random.default_rng(seed)
    t = np.linspace(0, 1, horizon)[None, :, None]
    freq, phase, amp = r.uniform(0.2, 1.0, (n, 1, D)), r.uniform(0, 2 * np.pi, (n, 1, D)), r.uniform(0.3, 1.0, (n, 1, D))
    return (0.5 + amp * np.sin(2 * np.pi * freq * t + phase)).astype(np.float32)


def fitted_tokenizer(scale=10.0, vocab=256, n=1500, **overrides) -> FastTokenizer:
    chunks = smooth_chunks(n)
    cfg = fast_config(scale=scale, vocab_size=vocab, max_tokens_quantile=1.0, **overrides)
    return build_tokenizer(cfg, chunks.reshape(-1, D), chunks)


@pytest.fixture(scope="module")
def tok10():
    return fitted_tokenizer()


# ---------------------------------------------------------------- the transform
@pytest.mark.parametrize(("scale", "vocab"), [(10.0, 256), (100.0, 1024)])
def test_round_trip_error_follows_from_the_scale(scale, vocab):
    tok = fitted_tokenizer(scale, vocab)
    assert tok.config.num_slots == tok.config.max_tokens + 1 and tok.config.levels == (vocab + 1,)
    a = torch.from_numpy(smooth_chunks(300, seed=0))  # chunks of the fit: nothing clipped or truncated
    x = tok.normalize(a).double().numpy()
    ref_coeffs = np.rint(dct(x, axis=1, norm="ortho") * scale)  # FAST's own steps, computed here
    coords, labels = tok.quantize(tok.normalize(a))
    np.testing.assert_array_equal(coords.numpy(), ref_coeffs)
    recon = tok.decode(labels)
    ref = tok.unnormalize(torch.from_numpy(idct(ref_coeffs / scale, axis=1, norm="ortho")).float())
    torch.testing.assert_close(recon, ref, rtol=0, atol=1e-5)
    # The bound: each coefficient within 0.5 / scale, orthonormal inverse -> per-chunk MSE <= 0.25 / scale^2.
    mse = (tok.normalize(recon) - tok.normalize(a)).pow(2).mean(dim=(1, 2))  # (N,) normalized units
    assert (mse <= 0.25 / scale**2 * (1 + 1e-4)).all(), float(mse.max())
    # ... and of that order: a finer (or coarser) scale than the configured one would leave it (or break it).
    assert float(mse.mean()) > 0.1 / (12 * scale**2), float(mse.mean())
    # Compression: BPE merges the stream, so a smooth chunk takes fewer tokens than its H * D coefficients.
    counts = tok.token_counts(labels)
    assert int(counts.max()) < H * D, counts.max()
    if scale == 10.0:  # FAST's default: several coefficients per token on average
        assert float(counts.float().mean()) < 0.5 * H * D, counts.float().mean()
    assert (labels[torch.arange(len(labels)), counts, 0] == tok.end_id).all()  # END right after the tokens
    assert tok.num_malformed == 0 and tok.num_truncated == 0 and tok.num_clipped == 0


def test_coefficients_outside_the_fitted_range_are_clipped(tok10):
    a = torch.full((1, H, D), 50.0)  # far above the fit's range: DC coefficient beyond coeff_max
    coords, labels = tok10.quantize(tok10.normalize(a))
    assert int(coords.max()) == tok10.coeff_max and tok10.num_clipped > 0
    assert torch.isfinite(tok10.decode(labels)).all()


def test_feasibility_table():
    g = feasibility_table(np.array([2, 3]), num_slots=3, num_values=7)
    assert g[1, 0] and not g[0, 0]  # an empty stream still needs the end token's slot
    assert not g[3, 1]  # 1 coefficient: no token of length 1
    assert g[2, 2] and g[2, 3] and not g[1, 2]  # one token, then END
    assert g[3, 4] and g[3, 5] and g[3, 6] and not g[2, 5]  # two tokens (2+2, 2+3, 3+3), then END
    assert not g[3, 7] and not feasibility_table(np.array([2, 3]), 3, 8)[3, 7]  # 7 = 2+2+3: three tokens
    assert feasibility_table(np.array([2, 3]), 4, 7)[4, 7]


# ---------------------------------------------------------------- malformed sequences
def test_malformed_sequences_are_counted_and_decoded_by_zero_padding():
    tok = fitted_tokenizer(vocab=1024, n=30)  # few chunks: fewer merges than the vocabulary
    a = torch.from_numpy(smooth_chunks(30)[:4])  # chunks of the fit: none truncated
    labels = tok.encode(a)
    values, ok = tok.values_from_labels(labels)
    assert not ok.any()
    n = tok.token_counts(labels)
    bad = labels.clone()
    bad[0, n[0] - 1, 0] = tok.end_id  # the last token dropped: the stream is short
    bad[1, n[1], 0] = labels[1, 0, 0]  # one token too many (labels[1]'s first, appended)
    bad[2, :, 0] = tok.end_id  # nothing at all
    unused = [i for i in range(tok.vocab_size) if tok._token_len[i] < 0]
    assert unused  # the fit learned fewer merges than the vocabulary: those ids decode to nothing
    bad[3, 1, 0] = unused[0]  # an id the BPE never learned replaces the second token
    inserted = torch.cat([labels[:1, :1], torch.full((1, 1, 1), unused[0]), labels[:1, 1:-1]], dim=1)
    before = tok.num_malformed, tok.num_decoded
    recon = tok.decode(bad)
    assert tok.num_malformed - before[0] == 4 and tok.num_decoded - before[1] == 4
    assert tok.last_malformed.tolist() == [True, True, True, True]
    # An unknown id is malformed even where the rest of the stream has the right length (it is skipped).
    got_inserted, flagged = tok.values_from_labels(inserted)
    assert flagged.tolist() == [True]
    np.testing.assert_array_equal(got_inserted[0], values[0])
    chunk, mask = tok.decode_with_mask(torch.cat([labels[:1], bad[:1]]))
    assert mask.tolist() == [False, True]
    # The fallback: the coefficient stream truncated or padded with zeros to H * D, then decoded as usual.
    got, _ = tok.values_from_labels(bad)
    flat = values.reshape(4, -1)
    dropped = len(tok._token_values[int(labels[0, n[0] - 1, 0])])
    np.testing.assert_array_equal(got[0].reshape(-1), np.concatenate([flat[0, :-dropped], np.zeros(dropped, np.int64)]))
    np.testing.assert_array_equal(got[1], values[1])  # the extra token is cut off
    np.testing.assert_array_equal(got[2], np.zeros((H, D), np.int64))
    first = len(tok._token_values[int(labels[3, 1, 0])])
    kept = np.concatenate([flat[3, : len(tok._token_values[int(labels[3, 0, 0])])],
                           flat[3, len(tok._token_values[int(labels[3, 0, 0])]) + first :]])
    np.testing.assert_array_equal(got[3].reshape(-1), np.concatenate([kept, np.zeros(first, np.int64)]))
    # An empty sequence is the zero chunk in normalized units: the middle of the q01..q99 range.
    torch.testing.assert_close(recon[2], tok.action_loc.expand(H, D), rtol=0, atol=1e-6)
    torch.testing.assert_close(chunk[1], recon[0], rtol=0, atol=0)


def test_real_time_chunking_blends_the_inverse_dct_chunk_with_the_prefix(tok10):
    # One deterministic pass (no sampler): rows of weight 1 are the prefix, weight 0 the un-steered chunk
    # exactly, and the ramp the per-step lerp, all in the tokenizer's normalized units.
    assert tok10.supports_prefix
    chunks = torch.from_numpy(smooth_chunks(2, seed=5))
    z_q = tok10.labels_to_coords(tok10.encode(chunks))
    plain = tok10.decode_coords(z_q)
    prefix = torch.from_numpy(smooth_chunks(2, seed=6))
    w = torch.tensor([1.0, 1.0, 0.5] + [0.0] * (H - 3))
    out = tok10.decode_coords(z_q, prefix=prefix, prefix_weights=w)
    torch.testing.assert_close(out[:, :2], prefix[:, :2], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(out[:, 3:], plain[:, 3:], atol=0, rtol=0)
    torch.testing.assert_close(out[:, 2], (prefix[:, 2] + plain[:, 2]) / 2, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="prefix and prefix_weights go together"):
        tok10.decode_coords(z_q, prefix=prefix)


def test_bad_labels_are_refused_naming_the_range(tok10):
    labels = tok10.encode(torch.from_numpy(smooth_chunks(2)))
    with pytest.raises(ValueError, match=r"expected values in \[0, vocab_size=256\] \(256 = end token\), got min=0 max=257"):
        bad = labels.clone()
        bad[0, 0, 0] = 0
        bad[1, 0, 0] = 257
        tok10.decode(bad)
    with pytest.raises(ValueError, match="integer tensor"):
        tok10.decode(labels.float())
    with pytest.raises(ValueError, match=r"labels must have shape \(B, L, M\)=\(B, \d+, 1\)"):
        tok10.decode(labels[:, :3])
    with pytest.raises(ValueError, match="has no BPE yet"):
        FastTokenizer(tok10.config).encode(torch.zeros(1, H, D))


# ---------------------------------------------------------------- the AR policy's side: loss mask, decoding
def test_loss_trains_up_to_the_first_end_token_only(tok10):
    labels = tok10.encode(torch.from_numpy(smooth_chunks(3, seed=7)))
    n = tok10.token_counts(labels)
    mask = tok10.label_mask(labels)
    assert mask.sum(dim=1).tolist() == (n + 1).tolist()  # the tokens and the first END
    ar = FactorizedARTransformer(tok10.config.levels, tok10.config.num_slots, 32, 1, 2, 64, 0.0)
    prefix = torch.randn(3, 2, 32)
    loss, _ = ar.loss(ar(prefix, labels), labels, reduction="none", mask=mask)
    # What follows the first END is padding: changing it changes nothing.
    after = labels.clone()
    for b in range(3):
        after[b, n[b] + 1 :, 0] = torch.randint(0, tok10.vocab_size, (after.shape[1] - n[b] - 1,))
    loss_after, _ = ar.loss(ar(prefix, after), after, reduction="none", mask=tok10.label_mask(labels))
    torch.testing.assert_close(loss_after, loss, rtol=0, atol=1e-6)
    # The first END itself is a target: the policy learns where to stop.
    moved = labels.clone()
    moved[:, :, 0] = torch.where(mask & (labels[..., 0] == tok10.end_id), torch.zeros_like(labels[..., 0]), labels[..., 0])
    loss_moved, _ = ar.loss(ar(prefix, labels), moved, reduction="none", mask=mask)
    assert (loss_moved != loss).all()
    # The per-sample loss is the mean over the kept slots.
    logits = ar(prefix, labels)[0]
    nll = torch.nn.functional.cross_entropy(logits.transpose(1, 2), labels[..., 0], reduction="none")
    torch.testing.assert_close(loss, (nll * mask).sum(1) / mask.sum(1), rtol=1e-6, atol=1e-6)


def test_constrained_decoding_only_emits_decodable_sequences(tok10):
    tok = tok10
    cfg = tok.config
    ar = FactorizedARTransformer(cfg.levels, cfg.num_slots, 32, 1, 2, 64, 0.0).eval()
    # A policy that prefers single-coefficient tokens: filling H * D values with them needs more slots than
    # the cap, so only a look-ahead over the remaining slots keeps the sequences decodable.
    with torch.no_grad():
        bias = ar.head.bias
        bias.fill_(-5.0)
        bias[torch.from_numpy(tok._token_len == 1)] = 5.0
        bias[tok.end_id] = 0.0
    assert H * D > cfg.max_tokens
    prefix = torch.randn(16, 2, 32)
    g = torch.Generator().manual_seed(0)
    for temperature in (0.0, 1.0):
        con = tok.decoding_constraint(16, "cpu", constrained=True)
        labels = ar.generate(prefix, temperature=temperature, generator=g, constraint=con)
        _, malformed = tok.values_from_labels(labels)
        assert not malformed.any() and con.done
        assert (tok.token_counts(labels) <= cfg.max_tokens).all()
        mask = tok.label_mask(labels)
        assert (labels[..., 0][~mask] == tok.end_id).all()  # END after END
    free = ar.generate(prefix, temperature=1.0, generator=g, constraint=tok.decoding_constraint(16, "cpu", constrained=False))
    assert tok.values_from_labels(free)[1].all()  # the same policy, unconstrained: nothing decodes


# ---------------------------------------------------------------- the artifact
def test_save_load_preserves_labels_decodes_fingerprint_and_records_kind(tok10, tmp_path):
    import tokenizers

    tok10.save_pretrained(tmp_path / "t", metrics={"recon_mse_normalized": 0.1})
    files = sorted(p.name for p in (tmp_path / "t").iterdir())
    assert files == sorted(["config.json", "model.safetensors", "normalization.json", "metrics.json", "README.md", BPE_NAME])
    meta = json.loads((tmp_path / "t" / "config.json").read_text())
    assert meta["config"]["type"] == "fast" and meta["config"]["scale"] == 10.0
    assert meta["config"]["max_tokens"] == tok10.config.max_tokens
    assert tok10.config.num_slots == tok10.config.max_tokens + 1 and tok10.config.levels == (257,)
    # The BPE is a plain tokenizers JSON, the same bytes as the weights' bpe_json.
    text = (tmp_path / "t" / BPE_NAME).read_text()
    assert bytes(tok10.bpe_json.numpy()).decode() == text
    assert tokenizers.Tokenizer.from_file(str(tmp_path / "t" / BPE_NAME)).get_vocab() == tok10._bpe.get_vocab()
    again = ActionTokenizer.from_pretrained(tmp_path / "t")
    assert isinstance(again, FastTokenizer) and again.coeff_range.tolist() == tok10.coeff_range.tolist()
    a = torch.from_numpy(smooth_chunks(64, seed=11))
    labels = tok10.encode(a)
    assert torch.equal(again.encode(a), labels)
    assert torch.equal(again.decode(labels), tok10.decode(labels))
    assert again.fingerprint() == tok10.fingerprint()
    assert f"fingerprint `{tok10.fingerprint()}`" in (tmp_path / "t" / "README.md").read_text()
    assert isinstance(FastTokenizer.from_pretrained(tmp_path / "t"), FastTokenizer)
    with pytest.raises(ValueError, match="type 'fast', not one BinTokenizer loads \\('bin'\\)"):
        BinTokenizer.from_pretrained(tmp_path / "t")


def test_push_to_hub_uploads_the_saved_artifact(tok10, tmp_path, monkeypatch):
    """push_to_hub (LeRobot's HubMixin) uploads one folder holding exactly what save_pretrained writes, the BPE
    file included; save_pretrained(push_to_hub=True) saves locally and uploads the same. No network: HfApi is faked."""
    from types import SimpleNamespace

    uploads = []

    class FakeApi:
        def __init__(self, token=None):
            pass

        def create_repo(self, repo_id, private=None, exist_ok=False):
            return SimpleNamespace(repo_id=repo_id)

        def upload_folder(self, repo_id, folder_path, **kwargs):
            folder = Path(folder_path)
            uploads.append((repo_id, {p.name: p.read_bytes() for p in folder.iterdir()}))
            return f"https://hub/{repo_id}/commit"

    monkeypatch.setattr("lerobot.utils.hub.HfApi", FakeApi)
    assert tok10.push_to_hub("user/fast") == "https://hub/user/fast/commit"
    tok10.save_pretrained(tmp_path / "t", push_to_hub=True, repo_id="user/fast2")
    saved = {p.name: p.read_bytes() for p in (tmp_path / "t").iterdir()}
    assert [repo for repo, _ in uploads] == ["user/fast", "user/fast2"]
    assert sorted(saved) == sorted(["config.json", "model.safetensors", "normalization.json", "metrics.json", "README.md",
                                    BPE_NAME])
    for _, files in uploads:
        assert files == saved


def test_saving_over_an_artifact_replaces_it_whole(tok10, tmp_path):
    """No file of the previous artifact stays behind (a stale fast_bpe.json beside a bin tokenizer)."""
    tok10.save_pretrained(tmp_path / "t")
    ranged = build_tokenizer(BinTokenizerConfig(horizon=H, num_bins=16), smooth_chunks(50).reshape(-1, D))
    ranged.save_pretrained(tmp_path / "t")
    assert BPE_NAME not in {p.name for p in (tmp_path / "t").iterdir()}
    assert isinstance(ActionTokenizer.from_pretrained(tmp_path / "t"), BinTokenizer)
    assert not [p for p in tmp_path.iterdir() if p.name != "t"]  # no temp dir left beside it


def test_from_pretrained_downloads_a_hub_id_and_reads_a_directory_without_the_hub(tok10, tmp_path, monkeypatch):
    import huggingface_hub

    tok10.save_pretrained(tmp_path / "t")
    calls = []

    def fake_snapshot_download(repo_id, **kwargs):
        calls.append((repo_id, kwargs))
        return str(tmp_path / "t")

    monkeypatch.setattr(huggingface_hub, "snapshot_download", fake_snapshot_download)
    assert ActionTokenizer.from_pretrained(tmp_path / "t").fingerprint() == tok10.fingerprint()
    assert calls == []  # a local directory: no hub call
    again = ActionTokenizer.from_pretrained("user/fast", revision="v1", local_files_only=True)
    assert isinstance(again, FastTokenizer) and again.fingerprint() == tok10.fingerprint()
    ((repo_id, kwargs),) = calls
    assert repo_id == "user/fast" and kwargs["revision"] == "v1" and kwargs["local_files_only"] is True
    assert {"*.json", "*.safetensors"} <= set(kwargs["allow_patterns"])


def test_fingerprint_covers_the_bpe_and_the_fast_fields(tok10):
    other_data = build_tokenizer(tok10.config, smooth_chunks(1500, seed=3).reshape(-1, D), smooth_chunks(1500, seed=3))
    assert other_data.fingerprint() != tok10.fingerprint()  # another BPE (and range)
    refit = fitted_tokenizer()
    assert refit.fingerprint() == tok10.fingerprint()  # the fit is deterministic
    assert fitted_tokenizer(scale=11.0).fingerprint() != tok10.fingerprint()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"scale": 0.0}, r"FastTokenizerConfig.scale must be a finite number in \(0, inf\), got 0.0"),
        ({"scale": float("inf")}, r"FastTokenizerConfig.scale must be a finite number in \(0, inf\), got inf"),
        ({"vocab_size": 1}, r"FastTokenizerConfig.vocab_size must be an integer >= 2, got 1"),
        ({"max_tokens": 0}, r"FastTokenizerConfig.max_tokens must be an integer >= 1, got 0"),
        ({"max_tokens_quantile": 0.0}, r"FastTokenizerConfig.max_tokens_quantile must be a finite number in \(0, 1\], got 0.0"),
        ({"max_tokens_quantile": 1.5}, r"FastTokenizerConfig.max_tokens_quantile must be a finite number in \(0, 1\], got 1.5"),
    ],
)
def test_bad_config_is_refused_naming_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        fast_config(**overrides)


def test_fit_refuses_a_vocabulary_smaller_than_the_coefficient_range():
    chunks = smooth_chunks(200)
    with pytest.raises(ValueError, match=r"vocab_size must cover every rounded DCT coefficient .*expected >= \d+ .*got 8"):
        build_tokenizer(fast_config(vocab_size=8), chunks.reshape(-1, D), chunks)
    with pytest.raises(ValueError, match=r"max_tokens=1 is too small"):
        build_tokenizer(fast_config(max_tokens=1), chunks.reshape(-1, D), chunks)


def test_the_cap_is_the_configured_quantile_of_the_training_token_counts():
    chunks = smooth_chunks(800)
    full = build_tokenizer(fast_config(vocab_size=256, max_tokens_quantile=1.0), chunks.reshape(-1, D), chunks)
    counts = full.token_counts(full.encode(torch.from_numpy(chunks))).numpy()  # nothing truncated at the max
    assert full.config.max_tokens == counts.max()
    tok = build_tokenizer(fast_config(vocab_size=256, max_tokens_quantile=0.9), chunks.reshape(-1, D), chunks)
    assert tok.bpe_json.numpy().tobytes() == full.bpe_json.numpy().tobytes()  # the same BPE, a lower cap
    assert tok.config.max_tokens == int(np.ceil(np.quantile(counts, 0.9))) < counts.max()
    assert tok.fit_stats["share_above_cap"] == pytest.approx(float((counts > tok.config.max_tokens).mean()))
    assert 0 < tok.fit_stats["share_above_cap"] <= 0.1
    assert tok.fit_stats["tokens_per_chunk"]["max"] == counts.max()


def test_an_explicit_cap_truncates_and_is_counted():
    chunks = smooth_chunks(600)
    tok = build_tokenizer(fast_config(vocab_size=256, max_tokens=6), chunks.reshape(-1, D), chunks)
    assert tok.config.num_slots == 7 and tok.fit_stats["max_tokens_source"] == "max_tokens"
    above = tok.fit_stats["share_above_cap"]
    assert 0 < above <= 1 and tok.fit_stats["num_above_cap"] == round(above * 600)
    labels = tok.encode(torch.from_numpy(chunks))
    assert tok.num_truncated == tok.fit_stats["num_above_cap"]
    _, malformed = tok.values_from_labels(labels)
    assert malformed.sum() == tok.num_truncated  # truncated = short stream: the high frequencies are zero


# ---------------------------------------------------------------- lerobot-baat-train-tokenizer
FH = 8  # the tiny dataset's episodes are 40-60 frames


@pytest.fixture(scope="module")
def fitted(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("fast") / "fit"
    repo_id, root = tiny_dataset
    cfg = draccus.parse(TrainTokenizerConfig, args=[
        f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--output_dir={out}", "--tokenizer.type=fast",
        f"--tokenizer.horizon={FH}", "--tokenizer.vocab_size=128", "--eval_fraction=0.2", "--device=cpu", "--seed=0",
    ])
    return train_tokenizer(cfg), out


def test_train_tokenizer_fits_fast_without_steps_and_reports_tokens(tiny_dataset, fitted):
    tok, out = fitted
    assert isinstance(tok, FastTokenizer) and list(tok.parameters()) == []
    assert not (out / "checkpoints").exists()
    metrics = json.loads((out / "tokenizer" / "metrics.json").read_text())
    assert metrics["train_steps"] == 0 and metrics["evaluated_on"] == "held-out episodes"
    assert 0 < metrics["recon_mse_normalized"] < 0.25 / 10**2
    fast = metrics["fast"]
    assert 1 <= fast["tokens_per_chunk"]["mean"] <= fast["tokens_per_chunk"]["max"] <= tok.config.max_tokens
    assert fast["malformed_rate"] == 0.0 and fast["slots"] == tok.config.num_slots
    # The fit: every frame's (padded) chunk of the training episodes, cap at the 99.5th percentile.
    data = load_episode_actions(*tiny_dataset)
    train_eps, _ = split_episodes(sorted(set(data.episode_index.tolist())), 0.2, 0)
    fit = fast["fit"]
    assert fit["num_chunks"] == int(np.isin(data.episode_index, train_eps).sum())
    assert fit["max_tokens"] == tok.config.max_tokens and fit["tokens_per_chunk"]["p99"] <= fit["max_tokens"]
    assert fit["share_above_cap"] <= 0.005 + 1e-9
    saved = ActionTokenizer.from_pretrained(out / "tokenizer")
    assert saved.fingerprint() == tok.fingerprint() and saved.metrics["fast"]["fit"] == fit
    assert json.loads((out / "train_config.json").read_text())["tokenizer"]["type"] == "fast"
    lo, hi = np.quantile(data.actions[np.isin(data.episode_index, train_eps)].astype(np.float64), [0.01, 0.99], axis=0)
    np.testing.assert_allclose((tok.action_loc - tok.action_scale).numpy(), lo, rtol=0, atol=1e-5)
    np.testing.assert_allclose((tok.action_loc + tok.action_scale).numpy(), hi, rtol=0, atol=1e-5)


def test_help_documents_the_fast_fields(capsys):
    with pytest.raises(SystemExit) as exit_info:
        draccus.parse(TrainTokenizerConfig, args=["--help"])
    assert exit_info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for field in ("--tokenizer.scale", "--tokenizer.vocab_size", "--tokenizer.max_tokens"):
        assert field in text


# ---------------------------------------------------------------- the AR policy on FAST tokens
def test_policy_trains_on_fast_labels_and_acts_in_raw_units(tiny_dataset, fitted):
    tok, out = fitted
    path = str(out / "tokenizer")
    cfg = tiny_policy_config(tokenizer=BAATTokenizerConfig(), tokenizer_path=path, tokenizer_steps=0)
    assert cfg.resolve_tokenizer().type == "fast" and not cfg.trains_tokenizer and cfg.constrained_decoding
    policy, pre, post, ds = build(tiny_dataset, cfg)
    assert isinstance(policy.tokenizer, FastTokenizer) and policy.tokenizer.fingerprint() == tok.fingerprint()
    assert policy.model.ar.levels == (129,) and policy.model.ar.num_slots == tok.config.max_tokens + 1
    optimizer, scheduler = make_optim(policy, 8)
    it = batches(ds, 16)
    first = None
    for _ in range(8):
        o = train_steps(policy, pre, optimizer, scheduler, it, 1)
        first = first if first is not None else o["ar_loss"]
    assert o["stage"] == 2 and np.isfinite(o["ar_loss"]) and o["ar_loss"] < first
    assert policy.labeler.num_lookups >= 7 and policy.labeler.num_encoded <= 1  # the offline table
    batch = pre(next(it))
    labels = policy.labeler.labels(batch["action"][:, 1:], batch["index"])
    assert torch.equal(labels, policy.tokenizer.encode(batch["action"][:, 1:]))
    # The policy's loss skips the padding after the first END: other padding, same loss.
    policy.eval()
    with torch.no_grad():
        loss, _ = policy.forward(batch)
        after = ~policy.tokenizer.label_mask(labels)
        assert after.any()
        repadded = labels.clone()
        repadded[..., 0][after] = 0
        loss_repadded, _ = policy.forward({**batch, "action.baat_labels": repadded})
    torch.testing.assert_close(loss_repadded, loss, rtol=0, atol=1e-6)
    policy.reset()
    obs = {"observation.state": torch.randn(2, 4), "observation.environment_state": torch.randn(2, 6), "task": ["a", "b"]}
    before = policy.tokenizer.num_malformed
    ad = tok.config.action_dim
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (2, ad) and torch.isfinite(action).all()
    chunk = policy.predict_action_chunk(pre(obs))  # raw units: decoded, then unnormalized
    assert chunk.shape == (2, FH, ad) and policy.tokenizer.num_malformed == before  # constrained: always decodes
    lo, hi = tok.action_loc - tok.action_scale, tok.action_loc + tok.action_scale
    span = hi - lo
    assert (chunk >= lo - span).all() and (chunk <= hi + span).all()
    # Free decoding: what does not decode is counted (and still gives a chunk).
    policy.config.constrained_decoding = False
    n0 = policy.tokenizer.num_decoded
    assert policy.predict_action_chunk(pre(obs)).shape == (2, FH, ad)
    assert policy.tokenizer.num_decoded == n0 + 2 and policy.tokenizer.last_malformed.shape == (2,)


def test_fast_policy_without_a_tokenizer_path_is_refused():
    from lerobot.configs.types import FeatureType, PolicyFeature

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    cfg = tiny_policy_config(
        tokenizer=FastTokenizerConfig(horizon=FH, max_tokens=10), use_task=False,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (4,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))},
    )
    with pytest.raises(ValueError, match=r"tokenizer_path is required for tokenizer.type='fast' .*--tokenizer.type=fast"):
        BAATPolicy(cfg)


def test_lerobot_train_on_fast_tokens_saves_reloads_and_predicts(tiny_dataset, fitted, tmp_path):
    tok, fit_out = fitted
    model = lerobot_train_on_tokenizer(fit_out / "tokenizer", tiny_dataset, tmp_path / "train", "fast")
    assert (model / "tokenizer" / BPE_NAME).read_bytes() == (fit_out / "tokenizer" / BPE_NAME).read_bytes()
    policy, _ = reload_and_act(model, FH, tok.config.action_dim)  # the BPE comes back from the policy's own weights
    assert isinstance(policy.tokenizer, FastTokenizer) and policy.tokenizer.fingerprint() == tok.fingerprint()
    assert policy.tokenizer.num_malformed == 0


# ---------------------------------------------------------------- scripts/compare_metaworld.py: the baat_fast row
def test_compare_harness_baat_fast_row_is_baat_on_a_fitted_fast_tokenizer(tmp_path):
    import importlib
    import shlex

    from baat_testing import record_reach_demos

    compare = importlib.import_module("lerobot_baat.benchmark.compare")
    from lerobot_baat.benchmark.compare.settings import DEFAULT_METHODS, PIXEL_DEFAULT_METHODS

    assert "baat_fast" not in DEFAULT_METHODS + PIXEL_DEFAULT_METHODS  # opt-in: run when named
    demos = record_reach_demos(tmp_path / "demos", "local/cmp")
    out = tmp_path / "dry"
    assert compare.main(["--dataset-root", str(demos), "--repo-id", "local/cmp", "--tasks", "reach-v3", "--out", str(out),
                         "--preset", "smoke", "--dry-run", "--methods", "baat,baat_fast", "--tokenizer-steps", "5"]) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    tok = next(c for c in cmds if c[0].endswith("lerobot-baat-train-tokenizer") and "/runs/baat_fast/" in " ".join(c))
    assert "--tokenizer.type=fast" in tok
    assert not any(a.startswith(("--config_path", "--steps", "--tokenizer.align_weight")) for a in tok)
    train = {m: next(c for c in cmds if c[0].endswith("lerobot-train") and f"--job_name={m}_s1000" in c)
             for m in ("baat", "baat_fast")}
    assert f"--policy.tokenizer_path={out}/runs/baat_fast/seed1000/tokenizer/tokenizer" in train["baat_fast"]
    differ = {a.split("=")[0] for a in set(train["baat"]) ^ set(train["baat_fast"])}
    assert differ == {"--policy.tokenizer_path", "--policy.token_cache_dir", "--output_dir", "--job_name"}, differ
    # The harness reads a fast tokenizer's tokens per chunk and malformed decodes from its metrics.json.
    fields = compare.running.tokenizer_result_fields({"recon_mse_normalized": 0.01, "fast": {
        "tokens_per_chunk": {"mean": 12.5, "p99": 20.0, "max": 24.0}, "malformed_rate": 0.002, "slots": 25}},
        {"type": "fast", "horizon": H, "action_dim": D, "max_tokens": 24, "vocab_size": 1024})
    assert fields == {"tokenizer_type": "fast", "tokenizer_recon_mse": 0.01, "tokenizer_tokens_per_chunk": 12.5,
                      "tokenizer_labels_per_chunk": 12.5, "tokenizer_tokens_p99": 20.0, "tokenizer_malformed_rate": 0.002}
