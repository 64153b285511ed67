"""The embedded benchmarks: state-only MetaWorld and ALOHA environments (`envs/`), their scripted experts
and recorders, the embodiment table, replay success of a tokenizer, closed-loop boundary jumps, per-task
reports and the comparison harness (`compare`, behind `scripts/compare_metaworld.py`).

Imports point one way: benchmark -> policy and tokenizer.
"""
