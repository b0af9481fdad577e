"""eor: the edge-of-reach benchmark (Gymnasium environments for the RAVL paper).

`import eor_envs` registers every environment id (see :mod:`eor_envs.registration`).
"""

from .registration import register_all, registered_ids

__version__ = "0.1.0"

register_all()

__all__ = ["__version__", "registered_ids"]
