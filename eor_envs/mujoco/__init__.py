"""The MuJoCo oracle suite: Hopper-v5, HalfCheetah-v5, Walker2d-v5 as true-dynamics rollout envs.

* :mod:`.tasks` — per-task specs: obs <-> (qpos, qvel), v5 rewards and terminations (NumPy only).
* :mod:`.oracle` — :class:`~.oracle.MujocoOracleDynamics` (batched `mujoco.rollout`) and the
  `eor/{Hopper,HalfCheetah,Walker2d}Oracle-v0` entry points.
* :mod:`.starts` — start states from a dataset or v5's reset distribution.
* :mod:`.evaluation_env` — the real v5 env a dataset's agents are evaluated on.

This package imports nothing heavy itself: `tasks` stays importable without mujoco.
"""
