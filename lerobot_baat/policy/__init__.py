"""The BAAT policy (paper §III-D) as a LeRobot policy type, `--policy.type=baat`.

LeRobot's trio, found by its naming convention: `configuration_baat` (`BAATConfig`), `modeling_baat`
(`BAATPolicy`: orchestrates the two stages, the token cache, the action queue and the executed history;
`BAATModel`: the observation encoder and the AR transformer), `processor_baat`
(`make_baat_pre_post_processors`: LeRobot's default steps). The math lives in `nn.Module`s that know
nothing of LeRobot batches: `ar_transformer` (factorized AR heads), `observation_encoder` (+
`text_encoding`). Also: `tokenizer_setup` (the policy's tokenizer: loading, action statistics),
`token_cache` (the frozen tokenizer's labels, computed once), `rtc` (LeRobot's real-time chunking
arguments -> the decoder's prefix), `schedulers` (the two-stage LR schedule), `server`
(`lerobot-baat-policy-server`, async inference with executed history).

Imports point one way: policy -> tokenizer, never the benchmark. Nothing is imported here, so that
LeRobot's import of `lerobot_baat.policy.modeling_baat` stays as cheap as the module itself.
"""
