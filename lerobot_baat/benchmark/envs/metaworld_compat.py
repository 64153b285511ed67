"""MetaWorld 3.0.0 on MuJoCo >= 4, for every env that imports it: ours and LeRobot's own ``metaworld`` type.

MetaWorld 3.0.0 writes 11 values per weld constraint, but MuJoCo >= 4 has 12 (``mjNEQDATA``), so every
MetaWorld env crashes in ``reset_mocap_welds`` (``could not broadcast input array from shape (11,) into shape
(12,)``). `patch_metaworld` replaces that method by one that writes the same 11 values and zeroes the 12th
(MuJoCo 4's changelog: a zero ``eq_data[11]`` means "use the given relative pose", which is MetaWorld
3.0.0's behaviour on MuJoCo 3); on MuJoCo 3 the method is left alone.

LeRobot's ``lerobot-eval --env.type=metaworld`` imports MetaWorld itself, after it has imported this plugin
(``register_third_party_plugins``), and, with more than one env per task, in forkserver worker processes that
never import the plugin. So `install` (run when the plugin is imported) patches MetaWorld right after any
later import of ``metaworld.sawyer_xyz_env`` (a post-import hook on ``sys.meta_path``, which costs nothing
until then), and adds this module to the forkserver's preload list, so the workers forked from it carry the
hook too. Nothing here imports MuJoCo or MetaWorld before they are imported anyway.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import logging
import sys

logger = logging.getLogger(__name__)

_TARGET = "metaworld.sawyer_xyz_env"
# anchor(3)=0, relpos(3)=0, relquat(4)=(-1,0,0,0), torquescale=5: MetaWorld 3.0.0's weld row.
_WELD_ROW = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 5.0)


def _patched_reset_mocap_welds(self) -> None:
    """MetaWorld 3.0.0's ``reset_mocap_welds`` with rows sized to MuJoCo's ``mjNEQDATA``."""
    import mujoco
    import numpy as np

    model = self.model
    if model.nmocap > 0 and model.eq_data is not None:
        for i in range(model.eq_data.shape[0]):
            if model.eq_type[i] == mujoco.mjtEq.mjEQ_WELD:
                row = np.zeros(model.eq_data.shape[1], dtype=np.float64)
                row[: len(_WELD_ROW)] = _WELD_ROW
                model.eq_data[i] = row


def patch_metaworld(sawyer_xyz_env_module) -> None:
    """Patch an imported ``metaworld.sawyer_xyz_env`` for MuJoCo's weld size (no-op on MuJoCo 3 or twice)."""
    import mujoco

    base = sawyer_xyz_env_module.SawyerMocapBase
    if getattr(mujoco, "mjNEQDATA", 11) != 11 and base.reset_mocap_welds is not _patched_reset_mocap_welds:
        logger.debug("Patching MetaWorld reset_mocap_welds for mjNEQDATA=%s", mujoco.mjNEQDATA)
        base.reset_mocap_welds = _patched_reset_mocap_welds


class _PatchingLoader(importlib.abc.Loader):
    """The real loader of ``metaworld.sawyer_xyz_env``, then `patch_metaworld` on the fresh module."""

    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        patch_metaworld(module)


class _PostImportPatcher(importlib.abc.MetaPathFinder):
    """Finds ``metaworld.sawyer_xyz_env`` with the other finders and wraps its loader."""

    def find_spec(self, fullname, path, target=None):
        if fullname != _TARGET:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _PatchingLoader(spec.loader)
        return spec


def install() -> None:
    """Patch MetaWorld now if it is imported, else on its import; in forkserver workers too."""
    if _TARGET in sys.modules:
        patch_metaworld(sys.modules[_TARGET])
    elif not any(isinstance(f, _PostImportPatcher) for f in sys.meta_path):
        sys.meta_path.insert(0, _PostImportPatcher())
    try:
        from multiprocessing import forkserver

        preload = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
        if __name__ not in preload:
            forkserver.set_forkserver_preload([*preload, __name__])
    except (ImportError, AttributeError, TypeError):  # a platform without forkserver
        pass


install()
