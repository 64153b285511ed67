"""OATTokenizer (`type="oat"`): OAT's recipe (Ordered Action Tokenization, Liu, Han, Gao, Zhao, Chen and Du
2026, arXiv 2602.04215) on BAAT's machinery, the paper's OAT baseline.

It is `BAATTokenizer` with another configuration, nothing of its own but the kind: the same attention
encoder with L slot ("register") tokens, FSQ, the single-pass (`transformer`) decoder, the same training
loop (`lerobot-baat-train-tokenizer --tokenizer.type=oat`) and artifact. What `type="oat"` sets
(`OATTokenizerConfig`'s defaults and fixed values; every field can be read back from config.json):

| field | oat | source |
|---|---|---|
| `fsq_levels` | (8, 5, 5, 5) | the issue / OAT's paper and public config (`quantizer.levels: [8, 5, 5, 5]`) |
| `register_attention` | "causal" | OAT: registers attend to every action step and causally to earlier registers; step tokens do not attend to registers (public `create_causal_last_mask`) |
| `nested_dropout` | "uniform", k ~ U{1..L} | the issue ("every prefix reconstructs"); OAT's public config trains powers of two only (`token_dropout_mode: pow2`), available as `nested_dropout="pow2"` |
| `decoder` | "transformer" (fixed) | OAT: a single-pass decoder (public `SinglePassDecoder`) |
| `use_history` | False (fixed) | OAT's decoder reads the tokens only |
| `pairing`, `align_weight` | "none", 0 (fixed) | OAT has no alignment |
| `rec_loss` | "mse" | OAT (`F.mse_loss(recons, nsamples)`) |
| `normalization` | "MIN_MAX" | OAT's public normalizer (`LinearNormalizer`, mode `limits`: per-dim min..max to [-1, 1]) |
| `num_slots` | 16 = BAAT's L | the same sequence for the same AR policy; OAT's public config has 8 registers for H = 32 (`--tokenizer.num_slots=8` gives it) |
| `horizon` | 20 | the issue (BAAT's H); OAT's public config has 32 |
| width, layers, dropout, steps, lr, batch | BAAT's (the preset's) | the issue: "at the same width and step budget as BAAT". OAT's public config: width 256, head dim 64, encoder 2 / decoder 4 layers, dropout 0.1, lr 5e-5, batch 256, EMA; configs/tokenizer_oat_cpu.yaml is BAAT's CPU preset with the attention backbone OAT's registers need |

Not reproduced: OAT's causal self-attention among the decoder's H step queries (`use_causal_decoder: true`
in its public config; our single-pass decoder's queries attend to each other bidirectionally), its
EMA of the weights and its AdamW betas (0.9, 0.95). Nested dropout's mask token: OAT replaces a dropped
register's embedding by a learned vector; here a dropped slot's coordinates are zeroed and a presence flag
is appended (`BAATTokenizer.decoder_codes`), so the decoder's input projection of the flag and its bias
play the mask token's part (one learned vector per slot position, with the slot position embedding).
"""

from __future__ import annotations

from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
from lerobot_baat.tokenizer.config import OATTokenizerConfig


class OATTokenizer(BAATTokenizer, config_class=OATTokenizerConfig):
    """BAAT's tokenizer under OAT's recipe (config kind "oat"): ordered slots, every prefix decodable."""

    card_title = "OAT action tokenizer"

    def card_lines(self) -> list[str]:
        c = self.config
        lines = super().card_lines()
        lines[:4] = [
            "Ordered Action Tokenization (OAT's recipe, lerobot-baat's implementation): FSQ codes of register",
            "tokens with causal attention among them, trained with nested dropout so that every prefix of the",
            "L slots decodes (`OATTokenizer.decode_prefix`). Train a BAAT AR policy on it with",
            "`lerobot-train --policy.type=baat --policy.tokenizer_path=<this repo or dir>`.",
        ]
        lines.append(f"- register attention `{c.register_attention}`, nested dropout `{c.nested_dropout}`, loss `{c.rec_loss}`")
        return lines
