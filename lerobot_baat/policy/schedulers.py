"""Learning-rate schedule for BAAT's two stages inside one `lerobot-train` run (design note 3).

`lerobot-train` builds one optimizer and one schedule before step 0. BAAT's policy puts the tokenizer's
parameters in a param group tagged `baat_stage="tokenizer"` and the policy's in one tagged
`baat_stage="policy"`. Each group gets warm-up then cosine decay to 10% *within its own stage*, and a
zero learning rate outside it. Parameters without gradients are skipped by AdamW (no weight decay
either), so the policy is not decayed during stage 1 and the frozen tokenizer does not move in stage 2;
the tests check both bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.optim.schedulers import LRSchedulerConfig
from torch.optim import Optimizer
from torch.optim.lr_scheduler import LambdaLR

from lerobot_baat.tokenizer.schedule import warmup_cosine


@LRSchedulerConfig.register_subclass("baat_two_stage")
@dataclass
class BAATTwoStageSchedulerConfig(LRSchedulerConfig):
    # Warm-up steps at the start of each stage.
    num_warmup_steps: int | None = 500
    # Steps of stage 1 (tokenizer); 0 = a pretrained tokenizer, the whole run is stage 2.
    tokenizer_steps: int = 0

    def build(self, optimizer: Optimizer, num_training_steps: int) -> LambdaLR:
        warmup = self.num_warmup_steps or 0
        switch = self.tokenizer_steps
        if switch >= num_training_steps:
            raise ValueError(
                f"--policy.tokenizer_steps={switch} must be below --steps={num_training_steps}: the steps after "
                "it train the policy (stage 2)"
            )

        def stage_lambda(stage: str | None):
            if stage == "tokenizer":
                return lambda s: warmup_cosine(s, 0, switch, min(warmup, max(switch // 10, 1)))
            if stage == "policy":
                return lambda s: warmup_cosine(s, switch, num_training_steps, warmup)
            # A group from `--use_policy_training_preset=false`: one schedule over the whole run.
            return lambda s: warmup_cosine(s, 0, num_training_steps, warmup)

        lambdas = [stage_lambda(g.get("baat_stage")) for g in optimizer.param_groups]
        return LambdaLR(optimizer, lambdas, -1)
