"""Kind "oat": OAT's recipe on BAATTokenizer.

Exact claims: with causal register attention the encoder output of slot l does not depend on the queries
of slots > l (and does with BAAT's bidirectional attention); a slot past the decoded prefix k does not
change the decoded chunk; training samples k over 1..L; the MSE option is the loss that is returned;
the artifact records `type: oat` and reloads with the same labels and fingerprint; the fingerprint
hashes every config field (the ordered-tokenization options among them). Measured claim (a tiny tokenizer on smooth
chunks, 300 steps): with nested dropout the prefix error does not increase with k (5 percent slack) and
the 1-slot prefix is at least 2x better than without nested dropout. Then `lerobot-baat-train-tokenizer --tokenizer.type=oat`, the AR
policy on oat labels (`lerobot-train --policy.tokenizer_path`, select_action) and the harness row.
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

import lerobot_baat  # noqa: F401  (registers the tokenizer kinds and the policy)
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer, nested_keep
from lerobot_baat.tokenizer.base import ActionTokenizer, make_tokenizer
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, OATTokenizerConfig, TokenizerConfig
from lerobot_baat.tokenizer.encoder import ChunkEncoder
from lerobot_baat.tokenizer.oat_tokenizer import OATTokenizer
from lerobot_baat.tokenizer.train import TrainTokenizerConfig, train_tokenizer

H, D, L = 8, 4, 4
TINY = dict(horizon=H, num_slots=L, dim_model=32, n_encoder_layers=1, n_decoder_layers=1, n_heads=2, dim_feedforward=64,
            dropout=0.0)


def oat_config(**overrides) -> OATTokenizerConfig:
    return OATTokenizerConfig(**{"action_dim": D, **TINY, **overrides})


def oat_tokenizer(seed=0, **overrides) -> OATTokenizer:
    torch.manual_seed(seed)
    return make_tokenizer(oat_config(**overrides))


def chunks(n, h=H, d=D, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, h, d, generator=g)


# ---------------------------------------------------------------- the recipe
def test_type_oat_sets_oats_recipe():
    c = oat_config()
    assert (c.register_attention, c.nested_dropout, c.rec_loss, c.normalization) == ("causal", "uniform", "mse", "MIN_MAX")
    assert c.type == "oat" and TokenizerConfig.from_dict({"type": "oat"}) == OATTokenizerConfig()
    assert (c.decoder, c.use_history, c.pairing, c.align_weight) == ("transformer", False, "none", 0.0)
    assert c.fsq_levels == (8, 5, 5, 5) and c.trainable and not c.alignment_enabled
    assert OATTokenizerConfig().num_slots == 16 and OATTokenizerConfig().horizon == 20
    b = BAATTokenizerConfig()
    assert (b.register_attention, b.nested_dropout, b.rec_loss) == ("bidirectional", "none", "smooth_l1")
    assert isinstance(oat_tokenizer(), OATTokenizer)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"register_attention": "full"}, r"register_attention must be one of \['bidirectional', 'causal'\], got 'full'"),
        ({"nested_dropout": "half"}, r"nested_dropout must be one of \['none', 'uniform', 'pow2'\], got 'half'"),
        ({"rec_loss": "l1"}, r"rec_loss must be one of \['smooth_l1', 'mse'\], got 'l1'"),
        ({"backbone": "mlp"}, r"OATTokenizerConfig.register_attention must be 'bidirectional' with backbone='mlp'"),
        ({"nested_dropout": "pow2", "num_slots": 6}, r"num_slots must be a power of two with nested_dropout='pow2', got 6"),
    ],
)
def test_bad_config_is_refused_naming_the_field(overrides, message):
    with pytest.raises(ValueError, match=message):
        oat_config(**overrides)


@pytest.mark.parametrize("field", ["decoder", "pairing", "align_weight", "use_history", "overlap_weight"])
def test_what_oats_recipe_fixes_cannot_be_set(field):
    """OAT has no sampler, no history and no alignment: those are not fields of its config, so setting one is
    an error naming it, from a preset or config.json (from_dict) and on the command line (draccus)."""
    with pytest.raises(ValueError, match=rf"OATTokenizerConfig \(type 'oat'\) has no fields \['{field}'\]"):
        TokenizerConfig.from_dict({"type": "oat", field: 0})
    with pytest.raises(draccus.utils.DecodingError, match=rf"`{field}` are not valid for OATTokenizerConfig"):
        draccus.parse(TrainTokenizerConfig, args=["--tokenizer.type=oat", f"--tokenizer.{field}=0"])


# ---------------------------------------------------------------- causal register attention
@pytest.mark.parametrize("attention", ["causal", "bidirectional"])
def test_a_slot_does_not_read_later_slots_under_causal_attention(attention):
    torch.manual_seed(0)
    enc = ChunkEncoder(action_dim=D, horizon=H, num_slots=6, code_dim=4, d_model=32, n_layers=2, n_heads=2,
                       dim_feedforward=64, dropout=0.0, register_attention=attention)
    with torch.no_grad():
        enc.project.weight.normal_()  # O(1) outputs, so that a dependency shows far above float noise
    a = chunks(3)
    before = enc(a)
    j = 3
    with torch.no_grad():
        enc.slot_tokens[j] += torch.randn(32)  # another query for slot j
    after = enc(a)
    change = (after - before).abs().amax(dim=(0, 2))  # (L,)
    assert (change[j:] > 1e-3).all()  # slot j and the slots after it read slot j
    if attention == "causal":
        assert torch.equal(after[:, :j], before[:, :j])  # slots < j never read slot j (nor steps that read it)
    else:
        assert (change[:j] > 1e-3).all()  # BAAT's bidirectional attention: every slot reads every slot


def test_oat_encoder_holds_the_causal_mask_and_baats_state_dict_is_unchanged():
    tok = oat_tokenizer()
    assert tok.encoder.attn_mask is not None and "encoder.attn_mask" not in tok.state_dict()
    baat = BAATTokenizer(BAATTokenizerConfig(action_dim=D, **TINY))
    assert baat.encoder.attn_mask is None and baat.decoder.code_dim == 4 and tok.decoder.code_dim == 5


# ---------------------------------------------------------------- nested dropout
@pytest.mark.parametrize("k", [1, 2, 3])
def test_slots_past_the_prefix_do_not_change_the_decoded_chunk(k):
    tok = oat_tokenizer().eval()
    with torch.no_grad():
        tok.decoder.backbone.head.weight.normal_()  # the head is zero-initialized: make the output depend on the code
    a = chunks(5)
    labels = tok.encode(a)
    other = labels.clone()
    g = torch.Generator().manual_seed(1)
    for m, levels in enumerate(tok.config.fsq_levels):
        other[:, k:, m] = torch.randint(levels, (5, L - k), generator=g)
    assert not torch.equal(other, labels)
    assert torch.equal(tok.decode_prefix(other, k), tok.decode_prefix(labels, k))
    assert not torch.allclose(tok.decode_prefix(other, L), tok.decode_prefix(labels, L))  # all present: they do
    assert torch.equal(tok.decode_prefix(labels, L), tok.decode(labels))  # the full decode is the L-prefix


def test_training_decodes_random_prefixes(monkeypatch):
    """compute_loss hands the decoder a presence flag per slot: a prefix of random length k in 1..L."""
    tok = oat_tokenizer(num_slots=8).train()
    seen = []
    original = tok.decoder.training_prediction

    def spy(actions, codes, *args, **kwargs):
        seen.append(codes[..., -1].detach().clone())  # (B, L) presence flags
        return original(actions, codes, *args, **kwargs)

    monkeypatch.setattr(tok.decoder, "training_prediction", spy)
    torch.manual_seed(0)
    tok.compute_loss(chunks(512), torch.zeros(512, D), torch.zeros(512, dtype=torch.bool))
    flags = seen[0]
    k = flags.sum(dim=1).long()
    assert torch.equal(flags, (torch.arange(8)[None] < k[:, None]).float())  # a prefix
    assert set(k.tolist()) == set(range(1, 9))  # every length drawn
    counts = torch.bincount(k, minlength=9)[1:].float()
    assert counts.min() > 0.5 * counts.mean()  # ~uniform (64 expected each)
    pow2 = nested_keep(512, 8, "pow2", "cpu")
    assert set(pow2.tolist()) == {1, 2, 4, 8}
    assert torch.equal(nested_keep(4, 8, "none", "cpu"), torch.full((4,), 8))


def smooth_chunks(n, h=20, d=2, seed=0):
    """Smooth synthetic chunks: per dim a random mix of the first 4 cosines over the chunk."""
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, h)
    basis = torch.stack([torch.cos(np.pi * f * t) for f in range(4)])  # (4, H)
    coef = torch.randn(n, d, 4, generator=g) / torch.tensor([1.0, 1.5, 2.0, 3.0])
    return torch.einsum("ndf,fh->nhd", coef, basis)


def prefix_mse(tok, a, ks):
    labels = tok.encode(a)
    target = tok.normalize(a)
    return [float((tok.normalize(tok.decode_prefix(labels, k)) - target).pow(2).mean()) for k in ks]


def train_tiny(nested_dropout, steps=300, seed=0):
    torch.manual_seed(seed)
    cfg = OATTokenizerConfig(horizon=20, action_dim=2, num_slots=8, dim_model=32, n_encoder_layers=1,
                              n_decoder_layers=1, n_heads=2, dim_feedforward=64, dropout=0.0,
                              nested_dropout=nested_dropout, normalization="MEAN_STD")
    data = smooth_chunks(4096)
    tok = make_tokenizer(cfg, torch.zeros(2), torch.ones(2))
    opt = torch.optim.Adam(tok.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(seed)
    hist, mask = torch.zeros(64, 2), torch.zeros(64, dtype=torch.bool)
    for _ in range(steps):
        loss, _ = tok.compute_loss(data[torch.randint(len(data), (64,), generator=g)], hist, mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return tok.eval()


@pytest.fixture(scope="module")
def trained_pair():
    return train_tiny("uniform"), train_tiny("none")


def test_nested_dropout_orders_the_code_every_prefix_reconstructs(trained_pair):
    nested, plain = trained_pair
    held_out = smooth_chunks(512, seed=1)
    ks = [1, 2, 4, 8]
    err = prefix_mse(nested, held_out, ks)
    base = prefix_mse(plain, held_out, ks)
    print(f"prefix MSE k={ks}: nested {err}, without nested dropout {base}")
    # Measured once: nested [0.476, 0.447, 0.440, 0.441], without [1.23, 0.98, 0.69, 0.43].
    # Non-increasing in k (5 percent slack per doubling) and the whole code better than one slot.
    assert all(b <= a * 1.05 for a, b in zip(err, err[1:])), err
    assert err[-1] < 0.97 * err[0], err
    # Without nested dropout in training the 1-slot prefix is much worse (the code is not ordered).
    assert base[0] > 2 * err[0], (err, base)


# ---------------------------------------------------------------- the MSE loss
def test_mse_option_is_the_returned_reconstruction_loss():
    tok = oat_tokenizer(nested_dropout="none").train()  # dropout 0, every slot present: a deterministic pass
    a = 3.0 * chunks(6)
    valid = torch.ones(6, H, dtype=torch.bool)
    valid[:2, 5:] = False
    loss, stats = tok.compute_loss(a, torch.zeros(6, D), torch.zeros(6, dtype=torch.bool), valid)
    recon = tok.normalize(tok.decode(tok.encode(a)))
    sq = (recon - tok.normalize(a)).pow(2)  # (B, H, D)
    per_sample = (sq * valid[..., None]).sum(dim=(1, 2)) / (valid.sum(dim=1) * D)
    torch.testing.assert_close(loss, per_sample.mean(), rtol=1e-5, atol=1e-7)
    assert stats["rec_loss"] == pytest.approx(float(per_sample.mean()), rel=1e-5)
    huber = torch.nn.functional.smooth_l1_loss(recon, tok.normalize(a), beta=tok.config.smooth_l1_beta, reduction="none")
    assert abs(float(loss) - float(((huber * valid[..., None]).sum(dim=(1, 2)) / (valid.sum(dim=1) * D)).mean())) > 1e-3


# ---------------------------------------------------------------- artifact and fingerprints
def test_save_load_records_kind_and_keeps_labels_and_fingerprint(tmp_path):
    tok = oat_tokenizer()
    tok.set_normalization(torch.zeros(D), 2 * torch.ones(D))
    tok.save_pretrained(tmp_path / "t")
    meta = json.loads((tmp_path / "t" / "config.json").read_text())
    assert meta["config"]["type"] == "oat" and meta["config"]["nested_dropout"] == "uniform"
    again = ActionTokenizer.from_pretrained(tmp_path / "t")
    assert isinstance(again, OATTokenizer) and again.fingerprint() == tok.fingerprint()
    a = chunks(4)
    assert torch.equal(again.encode(a), tok.encode(a))
    assert torch.equal(again.decode_prefix(tok.encode(a), 2), tok.eval().decode_prefix(tok.encode(a), 2))
    assert "OAT action tokenizer" in (tmp_path / "t" / "README.md").read_text()


def test_fingerprint_hashes_every_config_field():
    """The same weights under a config that differs in one field (the ordering options included) are another tokenizer."""
    import copy
    import dataclasses

    torch.manual_seed(0)
    baat = BAATTokenizer(BAATTokenizerConfig(action_dim=D, **TINY))
    for change in ({"rec_loss": "mse"}, {"register_attention": "causal"}, {"smooth_l1_beta": 1.0}, {"align_weight": 0.3}):
        other = copy.deepcopy(baat)
        other.config = dataclasses.replace(baat.config, **change)
        assert other.fingerprint() != baat.fingerprint(), change


# ---------------------------------------------------------------- training CLI and the AR policy
@pytest.fixture(scope="module")
def trained(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("oat") / "train"
    repo_id, root = tiny_dataset
    cfg = draccus.parse(TrainTokenizerConfig, args=[
        f"--dataset.repo_id={repo_id}", f"--dataset.root={root}", f"--output_dir={out}", "--tokenizer.type=oat",
        f"--tokenizer.horizon={H}", f"--tokenizer.num_slots={L}", "--tokenizer.dim_model=32", "--tokenizer.n_heads=2",
        "--tokenizer.n_encoder_layers=1", "--tokenizer.n_decoder_layers=1", "--tokenizer.dim_feedforward=64",
        "--steps=8", "--batch_size=16", "--save_freq=8", "--log_freq=4", "--eval_fraction=0.2", "--device=cpu", "--seed=0",
    ])
    return train_tokenizer(cfg), out


def test_train_tokenizer_trains_kind_oat_and_reports_prefix_errors(trained):
    tok, out = trained
    assert isinstance(tok, OATTokenizer)
    metrics = json.loads((out / "tokenizer" / "metrics.json").read_text())
    assert metrics["train_steps"] == 8 and set(metrics["prefix_mse_normalized"]) == {"1", "2", "4"}
    assert metrics["prefix_mse_normalized"]["4"] == pytest.approx(metrics["recon_mse_normalized"], rel=1e-6)
    assert json.loads((out / "tokenizer" / "config.json").read_text())["config"]["type"] == "oat"
    assert ActionTokenizer.from_pretrained(out / "tokenizer").fingerprint() == tok.fingerprint()


def test_policy_trains_an_oat_tokenizer_then_the_ar_and_acts(tiny_dataset):
    cfg = tiny_policy_config(tokenizer=OATTokenizerConfig(**TINY), tokenizer_steps=3)
    assert cfg.trains_tokenizer
    policy, pre, post, ds = build(tiny_dataset, cfg)
    assert isinstance(policy.tokenizer, OATTokenizer) and policy.model.ar.num_slots == L
    optimizer, scheduler = make_optim(policy, 6)
    out = train_steps(policy, pre, optimizer, scheduler, batches(ds, 16), 6)
    assert out["stage"] == 2 and np.isfinite(out["ar_loss"])
    policy.eval()
    policy.reset()
    obs = {"observation.state": torch.randn(2, 4), "observation.environment_state": torch.randn(2, 6), "task": ["a", "b"]}
    assert policy.select_action(pre(obs)).shape == (2, D)


def test_lerobot_train_on_oat_tokens_saves_reloads_and_predicts(tiny_dataset, trained, tmp_path):
    tok, fit_out = trained
    model = lerobot_train_on_tokenizer(fit_out / "tokenizer", tiny_dataset, tmp_path / "train", "oat")
    policy, _ = reload_and_act(model, H, D)
    assert isinstance(policy.tokenizer, OATTokenizer) and policy.tokenizer.fingerprint() == tok.fingerprint()


# ---------------------------------------------------------------- the harness: the baat_oat row
def test_compare_harness_baat_oat_row_trains_oat_from_its_preset(tmp_path):
    import importlib
    import shlex

    from baat_testing import record_reach_demos

    compare = importlib.import_module("lerobot_baat.benchmark.compare")
    from lerobot_baat.benchmark.compare.settings import DEFAULT_METHODS, PIXEL_DEFAULT_METHODS

    assert "baat_oat" not in DEFAULT_METHODS + PIXEL_DEFAULT_METHODS  # opt-in: run when named
    demos = record_reach_demos(tmp_path / "demos", "local/cmp")
    out = tmp_path / "dry"
    assert compare.main(["--dataset-root", str(demos), "--repo-id", "local/cmp", "--tasks", "reach-v3", "--out", str(out),
                         "--preset", "smoke", "--dry-run", "--methods", "baat,baat_oat", "--tokenizer-steps", "5"]) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    tok = {m: next(c for c in cmds if c[0].endswith("lerobot-baat-train-tokenizer") and f"/runs/{m}/" in " ".join(c))
           for m in ("baat", "baat_oat")}
    preset = next(a.split("=", 1)[1] for a in tok["baat_oat"] if a.startswith("--config_path="))
    assert Path(preset).name == "tokenizer_oat_smoke.yaml"
    parsed = draccus.parse(TrainTokenizerConfig, config_path=preset, args=["--dataset.repo_id=x", "--output_dir=x"])
    assert parsed.tokenizer.type == "oat"
    assert not any(a.startswith("--tokenizer.align_weight") for a in tok["baat_oat"])
    assert "--steps=5" in tok["baat_oat"]  # the same tokenizer step budget as baat's
    train = {m: next(c for c in cmds if c[0].endswith("lerobot-train") and f"--job_name={m}_s1000" in c)
             for m in ("baat", "baat_oat")}
    assert f"--policy.tokenizer_path={out}/runs/baat_oat/seed1000/tokenizer/tokenizer" in train["baat_oat"]
    differ = {a.split("=")[0] for a in set(train["baat"]) ^ set(train["baat_oat"])}
    assert differ == {"--policy.tokenizer_path", "--policy.token_cache_dir", "--output_dir", "--job_name"}, differ
