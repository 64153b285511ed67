"""Where the time of a pixel MetaWorld step goes, and what cutting each part would cost in pixels.

    MUJOCO_GL=egl python scripts/benchmark_rendering.py --task=push-v3 --frames=10 --out=outputs/rendering.json

Measures, on one task, in milliseconds per step or frame (mean of ``--frames`` after one warm-up):

* ``lerobot_env_step``: LeRobot's own ``MetaworldEnv`` (``obs_type=pixels_agent_pos``, 480x480 corner2, what
  ``lerobot-eval --env.type=metaworld`` steps), with its ``physics_step`` (MetaWorld's step without a frame)
  and ``env_render`` (its renderer, context kept) parts;
* ``new_context_per_frame``: a ``mujoco.Renderer`` created, used once and closed per frame (the cost a
  per-frame context would add);
* per ``--sizes``: a kept ``mujoco.Renderer`` at that size, with MuJoCo's default scene and with shadows off;
* variants at 480: one render feature off or cheaper (reflection, shadows, skybox, haze, anti-aliasing, a
  smaller shadow map), each with the share of pixels that then differ from the default frame, so a variant
  that changes nothing (share 0) can be cut without the frames leaving LeRobot's.

The OpenGL backend is whatever ``MUJOCO_GL`` names (``egl``; ``osmesa`` needs libOSMesa on the library path
and ``PYOPENGL_PLATFORM=osmesa``). ``LP_NUM_THREADS`` sets Mesa's llvmpipe rasterizer threads (default: all
cores). Writes a JSON file and prints a table.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

logger = logging.getLogger("benchmark_rendering")


def _ms_per_call(fn: Callable[[], object], n: int) -> float:
    fn()  # warm-up: first-use allocations, shader compilation
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1000.0


def _diff_share(img: np.ndarray, ref: np.ndarray) -> float:
    """Share of pixels with any channel different."""
    return float((img != ref).any(axis=-1).mean())


def _renderer_frame(renderer, data, camera: str, flags: dict[int, int] | None = None) -> np.ndarray:
    """One frame with the scene flags in ``flags`` changed for this frame only."""
    renderer.update_scene(data, camera=camera)
    scene_flags = renderer.scene.flags
    saved = {flag: int(scene_flags[flag]) for flag in flags or {}}
    for flag, value in (flags or {}).items():
        scene_flags[flag] = value
    try:
        return renderer.render().copy()
    finally:
        for flag, value in saved.items():
            scene_flags[flag] = value


def benchmark(task: str, frames: int, sizes: list[int], seed: int) -> dict:
    """The measurements listed in the module docstring, as a dict."""
    from lerobot_baat.benchmark.envs.metaworld_state import _import_metaworld

    _import_metaworld()  # MetaWorld patched for MuJoCo >= 4 before LeRobot's env imports it
    import mujoco
    from lerobot.envs.metaworld import MetaworldEnv

    env = MetaworldEnv(task, obs_type="pixels_agent_pos")
    env.reset(seed=seed)
    inner = env._env  # MetaWorld's SawyerXYZEnv
    model, data, camera = inner.model, inner.data, env.camera_name
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-0.3, 0.3, size=(frames + 1, 4)).astype(np.float32)
    it = iter(np.concatenate([actions] * 4))
    out: dict = {
        "task": task, "frames": frames, "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "lp_num_threads": os.environ.get("LP_NUM_THREADS"), "cpu_count": os.cpu_count(),
        "machine": platform.processor() or platform.machine(), "mujoco": mujoco.__version__,
        "shadowsize": int(model.vis.quality.shadowsize), "offsamples": int(model.vis.quality.offsamples),
    }
    out["lerobot_env_step"] = _ms_per_call(lambda: env.step(next(it)), frames)
    out["physics_step"] = _ms_per_call(lambda: inner.step(next(it)), frames)
    out["env_render"] = _ms_per_call(inner.render, frames)
    try:
        from OpenGL import GL

        out["gl_renderer"] = GL.glGetString(GL.GL_RENDERER).decode()
    except Exception as err:  # a backend without a current context here
        out["gl_renderer"] = f"unknown ({err!r})"

    def new_context_frame():
        with mujoco.Renderer(model, 480, 480) as r:
            _renderer_frame(r, data, camera)

    out["new_context_per_frame"] = _ms_per_call(new_context_frame, max(2, frames // 3))

    out["sizes"] = {}
    shadow_off = {mujoco.mjtRndFlag.mjRND_SHADOW: 0}
    for size in sizes:
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), size)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), size)
        with mujoco.Renderer(model, size, size) as r:
            row = {"default": _ms_per_call(lambda: _renderer_frame(r, data, camera), frames),
                   "shadows_off": _ms_per_call(lambda: _renderer_frame(r, data, camera, shadow_off), frames)}
        out["sizes"][str(size)] = row

    variants: dict[str, dict] = {}
    flag_variants = {"reflection_off": "mjRND_REFLECTION", "shadows_off": "mjRND_SHADOW",
                     "skybox_off": "mjRND_SKYBOX", "haze_off": "mjRND_HAZE"}
    with mujoco.Renderer(model, 480, 480) as r:
        ref = _renderer_frame(r, data, camera)
        variants["default"] = {"ms": _ms_per_call(lambda: _renderer_frame(r, data, camera), frames),
                               "diff_share": 0.0}
        for name, flag in flag_variants.items():
            flags = {getattr(mujoco.mjtRndFlag, flag): 0}
            variants[name] = {"ms": _ms_per_call(lambda f=flags: _renderer_frame(r, data, camera, f), frames),
                              "diff_share": _diff_share(_renderer_frame(r, data, camera, flags), ref)}
    quality = model.vis.quality
    for name, attr, value in (("shadowsize_2048", "shadowsize", 2048), ("shadowsize_1024", "shadowsize", 1024),
                              ("no_antialiasing", "offsamples", 0)):
        old = getattr(quality, attr)
        setattr(quality, attr, value)  # read when the context is made
        try:
            with mujoco.Renderer(model, 480, 480) as r:
                variants[name] = {"ms": _ms_per_call(lambda: _renderer_frame(r, data, camera), frames),
                                  "diff_share": _diff_share(_renderer_frame(r, data, camera), ref)}
        finally:
            setattr(quality, attr, old)
    out["variants_480"] = variants
    env.close()
    return out


def print_table(res: dict) -> None:
    print(f"{res['task']}, MUJOCO_GL={res['mujoco_gl']}, {res['gl_renderer']}, LP_NUM_THREADS="
          f"{res['lp_num_threads']}, {res['cpu_count']} cores, mean of {res['frames']} frames (ms)")
    print(f"| LeRobot MetaworldEnv step (pixels_agent_pos, 480) | {res['lerobot_env_step']:.1f} |")
    print(f"| of which physics (MetaWorld step, no frame) | {res['physics_step']:.1f} |")
    print(f"| env renderer, one 480x480 frame (context kept) | {res['env_render']:.1f} |")
    print(f"| new GL context per frame, 480 | {res['new_context_per_frame']:.1f} |")
    for size, row in res["sizes"].items():
        print(f"| mujoco.Renderer {size}x{size}: default / shadows off | {row['default']:.1f} / "
              f"{row['shadows_off']:.1f} |")
    for name, row in res["variants_480"].items():
        print(f"| 480, {name} | {row['ms']:.1f} | pixels changed {100 * row['diff_share']:.1f}% |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="push-v3", help="MetaWorld task")
    parser.add_argument("--frames", type=int, default=10, help="timed frames per measurement (after a warm-up)")
    parser.add_argument("--sizes", default="480,128,96,64", help="square render sizes, comma list")
    parser.add_argument("--seed", type=int, default=0, help="reset seed")
    parser.add_argument("--out", type=Path, default=None, help="JSON file to write")
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error(f"--frames: expected an integer >= 1, got {args.frames}")
    try:
        sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    except ValueError:
        parser.error(f"--sizes: expected a comma list of integers, got {args.sizes!r}")
    if not sizes or min(sizes) < 1:
        parser.error(f"--sizes: expected positive sizes, got {args.sizes!r}")
    logging.basicConfig(level=logging.INFO)
    res = benchmark(args.task, args.frames, sizes, args.seed)
    print_table(res)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=1))
        logger.info("wrote %s", args.out)


if __name__ == "__main__":
    main()
