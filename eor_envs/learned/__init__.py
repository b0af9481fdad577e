"""Learned dynamics: a probabilistic ensemble trained on an offline dataset, used as an environment.

The standard design of MOPO / MOBILE / RAVL (the RAVL paper's appendix C): 7 Gaussian members,
5 elites, 4 hidden layers of 200 SiLU units, predicting the change in observation and the reward.

Modules (torch is imported only by the modules that need it, never by this package or by
`import eor_envs`; registration uses string entry points):

* :mod:`.ensemble` — the network (`GaussianEnsemble`, `EnsembleConfig`), batched over members.
* :mod:`.training` — `train_ensemble` with a held-out split, bootstrap, early stopping, resumable checkpoints.
* :mod:`.model_file` — the saved model: weights + the dataset id and checksum it was trained on.
* :mod:`.penalties` — reward penalties as pure functions (MOPO, ensemble disagreement) and their registry.
* :mod:`.dynamics` — `LearnedModelDynamics`, the :class:`~eor_envs.rollout.BatchedDynamics` of a model.
* :mod:`.env` — `make_model_vector_env` / `make_model_env` (ids `eor/{Hopper,HalfCheetah,Walker2d}Model-v0`).
* :mod:`.quality` — model-vs-oracle prediction error and per-step reward (the `eor model eval` report).
* :mod:`.cli` — the `eor model train|eval` command.
* :mod:`.datasets` — transitions of a dataset (via `eor_envs.data.load_transitions`) and their checksum.
* :mod:`.testing` — kwargs that build the model ids with an untrained model (registry-wide tests).
"""
