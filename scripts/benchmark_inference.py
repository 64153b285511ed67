"""Inference latency of BAAT next to LeRobot's in-tree ACT and Diffusion Policy, same observation/action sizes.

Measures, per policy and device (CPU, and CUDA when present), with random weights at batch size 1:
- per fresh chunk: `predict_action_chunk` (for BAAT split into AR decoding and decoder sampling),
- amortised per step: `select_action` over many steps (a chunk every `n_action_steps`);
- the cost of a decision against ACT of the same width: the BAAT cpu preset's and that ACT's fresh chunks timed
  in turn, `--repeats` rounds (`interleaved`), as the median of each round's ratio, which a machine whose
  speed drifts between the rows above (other jobs, other tenants of a host) leaves steadier.
Observation/action sizes default to MetaWorld-state: observation.state (4), observation.environment_state
(39), action (4). Writes a markdown table to stdout and --out.

    python scripts/benchmark_inference.py [--steps 96] [--repeats 5] [--threads 2] [--skip-dp-default]
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
from pathlib import Path

import torch

from lerobot_baat.benchmark.latency import interleaved, timed

logger = logging.getLogger("benchmark_inference")


def features(state_dim: int, env_dim: int, action_dim: int):
    from lerobot.configs.types import FeatureType, PolicyFeature

    inputs = {
        "observation.state": PolicyFeature(FeatureType.STATE, (state_dim,)),
        "observation.environment_state": PolicyFeature(FeatureType.ENV, (env_dim,)),
    }
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (action_dim,))}


def stats(dim: int) -> dict:
    return {"mean": torch.zeros(dim), "std": torch.ones(dim), "min": -torch.ones(dim), "max": torch.ones(dim)}


def make_policies(args, device: str):
    """(name, policy, n_action_steps) for each benchmarked configuration."""
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy

    import lerobot_baat  # noqa: F401
    from lerobot_baat.policy.configuration_baat import BAATConfig
    from lerobot_baat.policy.modeling_baat import BAATPolicy
    from lerobot_baat.tokenizer.config import tokenizer_config_from_yaml

    inputs, outputs = features(args.state_dim, args.env_dim, args.action_dim)
    ds_stats = {"action": stats(args.action_dim)}
    common = dict(input_features=inputs, output_features=outputs, device=device, push_to_hub=False)
    out = []
    cpu_tokenizer = tokenizer_config_from_yaml(Path(__file__).resolve().parents[1] / "configs" / "tokenizer_cpu.yaml")
    baat_cpu = BAATConfig(tokenizer=cpu_tokenizer, dim_model=128, n_layers=2, n_heads=4, dim_feedforward=512, dropout=0.0, **common)
    out.append((BAAT_ROW, BAATPolicy(baat_cpu, dataset_stats=ds_stats), 16))
    out.append(("BAAT paper size (AR 4x512, tokenizer 4+4x512)", BAATPolicy(BAATConfig(**common), dataset_stats=ds_stats), 16))
    out.append(("ACT default (4+1x512, chunk 100, exec 100)", ACTPolicy(ACTConfig(pretrained_backbone_weights=None, **common)), 100))
    out.append((
        "ACT chunk 20, exec 16 (BAAT's schedule)",
        ACTPolicy(ACTConfig(chunk_size=20, n_action_steps=16, pretrained_backbone_weights=None, **common)),
        16,
    ))
    out.append((  # the ACT of scripts/compare_metaworld.py
        ACT_ROW,
        ACTPolicy(ACTConfig(
            chunk_size=20, n_action_steps=16, dim_model=128, n_heads=4, dim_feedforward=512, n_encoder_layers=2,
            n_decoder_layers=1, n_vae_encoder_layers=2, pretrained_backbone_weights=None, **common,
        )),
        16,
    ))
    try:
        from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
        from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
    except ImportError as err:  # diffusers missing: say so in the table
        logger.warning("Diffusion Policy unavailable (%s); install the bench extra", err)
    else:
        out.append((
            "DP small (down_dims 64/128/256, horizon 16, exec 8, 10 steps)",
            DiffusionPolicy(DiffusionConfig(down_dims=(64, 128, 256), horizon=16, n_action_steps=8, num_inference_steps=10, **common)),
            8,
        ))
        if not args.skip_dp_default:
            out.append(("DP default (down_dims 512/1024/2048, horizon 64, exec 32, 100 steps)", DiffusionPolicy(DiffusionConfig(**common)), 32))
    return out


def obs(args, device, g):
    return {
        "observation.state": torch.randn(1, args.state_dim, generator=g).to(device),
        "observation.environment_state": torch.randn(1, args.env_dim, generator=g).to(device),
        "task": ["reach the target"],
    }


BAAT_ROW = "BAAT cpu preset (AR 2x128, configs/tokenizer_cpu.yaml)"
ACT_ROW = "ACT width 128 (2+1 layers), chunk 20, exec 16"


@torch.no_grad()
def decision_cost(policies, args, device) -> dict:
    """`interleaved` fresh chunks of ACT width 128 and the BAAT cpu preset (their names as keys)."""
    by_name = {name: policy.eval() for name, policy, _ in policies}
    o = obs(args, device, torch.Generator().manual_seed(0))

    def chunk(policy):
        def fn():
            policy.reset()
            policy.predict_action_chunk(o)
        return fn

    return interleaved({name: chunk(by_name[name]) for name in (ACT_ROW, BAAT_ROW)}, args.repeats, device)


@torch.no_grad()
def bench_one(name, policy, n_exec, args, device) -> dict:
    policy.eval()
    g = torch.Generator().manual_seed(0)
    policy.reset()
    o = obs(args, device, g)
    is_dp = type(policy).__name__ == "DiffusionPolicy"
    repeats = 1 if "DP default" in name else args.repeats

    def chunk():
        policy.reset()
        if is_dp:  # DP's chunk prediction reads its observation queues, filled by select_action
            policy.select_action(o)
        else:
            policy.predict_action_chunk(o)

    chunk()  # warm-up
    row = {"policy": name, "chunk_ms": statistics.median(timed(chunk, device) for _ in range(repeats))}
    if hasattr(policy, "predict_labels"):  # BAAT: split AR decoding and decoder sampling
        labels = policy.predict_labels(o)
        z_q = policy.tokenizer.labels_to_coords(labels)
        row["ar_ms"] = statistics.median(timed(lambda: policy.predict_labels(o), device) for _ in range(repeats))
        row["decoder_ms"] = statistics.median(
            timed(lambda: policy.tokenizer.decode_coords(z_q, num_steps=policy.config.decoder_inference_steps), device)
            for _ in range(repeats)
        )
    steps = n_exec * max(1, (args.steps if repeats > 1 else n_exec) // n_exec)
    policy.reset()
    observations = [obs(args, device, g) for _ in range(steps)]
    total = timed(lambda: [policy.select_action(x) for x in observations], device)
    row["amortised_ms"] = total / steps
    row["steps"] = steps
    row["params_m"] = sum(p.numel() for p in policy.parameters()) / 1e6
    logger.info("%s: %s", name, row)
    return row


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", force=True)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=96, help="select_action steps for the amortised time")
    p.add_argument("--repeats", type=int, default=5, help="chunks timed per policy (median)")
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    p.add_argument("--state-dim", type=int, default=4)
    p.add_argument("--env-dim", type=int, default=39)
    p.add_argument("--action-dim", type=int, default=4)
    p.add_argument("--skip-dp-default", action="store_true", help="skip LeRobot's default DP (~20 s per chunk on CPU)")
    p.add_argument("--out", type=Path, default=Path("outputs/benchmark_inference.md"))
    args = p.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    if args.threads:
        torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    rows, paired = [], []
    for device in devices:
        policies = make_policies(args, device)
        for name, policy, n_exec in policies:
            rows.append({"device": device, **bench_one(name, policy, n_exec, args, device)})
        paired.append((device, decision_cost(policies, args, device)))
        del policies
    lines = [
        f"### Inference latency, batch 1 (obs state {args.state_dim} + env {args.env_dim}, action {args.action_dim})",
        "",
        f"- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, torch "
        f"{torch.__version__}, {torch.get_num_threads()} threads; random weights; median of {args.repeats} chunks",
        "",
        "| device | policy | params (M) | per chunk (ms) | AR decoding (ms) | decoder sampling (ms) | amortised per step (ms) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ar = f"{r['ar_ms']:.1f}" if "ar_ms" in r else "-"
        dec = f"{r['decoder_ms']:.1f}" if "decoder_ms" in r else "-"
        lines.append(
            f"| {r['device']} | {r['policy']} | {r['params_m']:.1f} | {r['chunk_ms']:.1f} | {ar} | {dec} | {r['amortised_ms']:.2f} |"
        )
    for device, r in paired:
        lines += ["", f"Cost of a decision ({device}, fresh chunks timed in turn, {args.repeats} rounds): BAAT cpu preset "
                  f"{r[BAAT_ROW]:.1f} ms, ACT width 128 {r[ACT_ROW]:.1f} ms, per-round ratio (median) "
                  f"**{r[f'{BAAT_ROW}/{ACT_ROW}']:.2f}x**"]
    table = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table)
    print(table)


if __name__ == "__main__":
    main()
