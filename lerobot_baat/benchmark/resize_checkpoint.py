"""Add BAAT's registered image resize step to a LeRobot policy checkpoint's pre-processor.

    python -m lerobot_baat.benchmark.resize_checkpoint --policy_path=RUN/checkpoints/last/pretrained_model \
        --image_size=64

A policy trained on frames recorded at S px (``lerobot-baat-record-metaworld --obs_type=pixels_agent_pos
--image_size=S``) meets 480x480 frames in ``lerobot-eval --env.type=metaworld``. BAAT resizes them itself
(``--policy.image_size``); LeRobot's ACT and Diffusion Policy have no such step, so this inserts
``baat_image_resize`` (`BAATImageResizeProcessorStep`, the very step BAAT's pre-processor runs) into the
checkpoint's ``policy_preprocessor.json`` right before its normalizer, with LeRobot's own pipeline loader and
writer. ``lerobot-eval`` then rebuilds the step by its registry name (it imports this plugin), and every policy is
shown the same S x S frames. Frames already S x S (the training data) pass through unchanged, so the step may be
added before or after training. Running it again with the same size changes nothing; with another size it is an
error.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import tempfile
from pathlib import Path

logger = logging.getLogger(__name__)

PREPROCESSOR = "policy_preprocessor"  # LeRobot's name of a policy's pre-processor (its files' prefix)


def add_image_resize_step(policy_path: str | Path, image_size: int) -> bool:
    """Insert `BAATImageResizeProcessorStep(image_size)` before the normalizer of the checkpoint's pre-processor
    (rewritten in place); False when the checkpoint already resizes to ``image_size``."""
    from lerobot.processor import NormalizerProcessorStep, PolicyProcessorPipeline
    from lerobot.processor.converters import batch_to_transition, transition_to_batch

    from lerobot_baat.policy.configuration_baat import MIN_IMAGE_SIZE
    from lerobot_baat.policy.processor_baat import BAATImageResizeProcessorStep

    if isinstance(image_size, bool) or not isinstance(image_size, int) or image_size < MIN_IMAGE_SIZE:
        raise ValueError(f"image_size: expected an integer >= {MIN_IMAGE_SIZE} (px), got {image_size!r}")
    path = Path(policy_path)
    config = path / f"{PREPROCESSOR}.json"
    if not config.is_file():
        raise FileNotFoundError(f"policy_path: expected a policy checkpoint with {config}")
    pipeline = PolicyProcessorPipeline.from_pretrained(path, config_filename=config.name,
                                                       to_transition=batch_to_transition,
                                                       to_output=transition_to_batch)
    present = [s for s in pipeline.steps if isinstance(s, BAATImageResizeProcessorStep)]
    if present:
        if present[0].image_size != image_size:
            raise ValueError(f"image_size: {config} already resizes to {present[0].image_size} px, got "
                             f"{image_size}")
        return False
    at = next((i for i, s in enumerate(pipeline.steps) if isinstance(s, NormalizerProcessorStep)),
              len(pipeline.steps))
    pipeline.steps.insert(at, BAATImageResizeProcessorStep(image_size=image_size))
    # Written beside, then swapped in (the normalizer's state file is named by its step index, which moves, so the
    # file set changes): the old files are set aside first and put back if any new one fails to move in.
    with tempfile.TemporaryDirectory(dir=path) as tmp:
        written, aside = Path(tmp) / "new", Path(tmp) / "old"
        pipeline.save_pretrained(written, config_filename=config.name)
        aside.mkdir()
        for old in path.glob(f"{PREPROCESSOR}*"):
            old.rename(aside / old.name)
        moved: list[Path] = []
        try:
            for new in sorted(written.iterdir(), key=lambda f: f.name == config.name):  # the config last
                shutil.move(str(new), path / new.name)
                moved.append(path / new.name)
        except BaseException:
            for new in moved:
                new.unlink()
            for old in aside.iterdir():
                old.rename(path / old.name)
            raise
    logger.info("%s: baat_image_resize(%d) inserted at step %d", config, image_size, at)
    return True


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy_path", required=True, type=Path, help="a checkpoint's pretrained_model folder")
    p.add_argument("--image_size", required=True, type=int, help="side in px the frames are resized to")
    args = p.parse_args(argv)
    import lerobot_baat  # noqa: F401  (registers baat_image_resize and the policy types the checkpoint may need)

    add_image_resize_step(args.policy_path, args.image_size)


if __name__ == "__main__":
    main()
