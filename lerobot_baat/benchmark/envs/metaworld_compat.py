"""MetaWorld 3.0.0 on MuJoCo >= 4, for every env that imports it: ours and LeRobot's own ``metaworld`` type.

MetaWorld 3.0.0 writes 11 values per weld constraint, but MuJoCo >= 4 has 12 (``mjNEQDATA``), so every
MetaWorld env crashes in ``reset_mocap_welds`` (``could not broadcast input array from shape (11,) into shape
(12,)``). `patch_metaworld` replaces that method by one that writes the same 11 values and zeroes the 12th
(MuJoCo 4's changelog: a zero ``eq_data[11]`` means "use the given relative pose", which is MetaWorld
3.0.0's behaviour on MuJoCo 3); on MuJoCo 3 the method is left alone.

LeRobot's ``lerobot-eval --env.type=metaworld`` imports MetaWorld itself, after it has imported this plugin
(``register_third_party_plugins``), and, with more than one env per task, in forkserver worker processes that
never import the plugin. So `install` (run when the plugin is imported) patches MetaWorld right after any
later import of ``metaworld.sawyer_xyz_env`` (`lerobot_baat.post_import.when_imported`, which costs nothing
until then), and adds this module to the forkserver's preload list, so the workers forked from it carry the
hook too. Nothing here imports MuJoCo or MetaWorld before they are imported anyway.
"""

from __future__ import annotations

import logging

from lerobot_baat.post_import import when_imported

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


def install() -> None:
    """Patch MetaWorld now if it is imported, else on its import; in forkserver workers too."""
    when_imported(_TARGET, patch_metaworld)
    try:
        from multiprocessing import forkserver

        preload = list(getattr(forkserver._forkserver, "_preload_modules", ["__main__"]))
        if __name__ not in preload:
            forkserver.set_forkserver_preload([*preload, __name__])
    except (ImportError, AttributeError, TypeError):  # a platform without forkserver
        pass


install()
