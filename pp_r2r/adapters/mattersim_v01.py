"""``import MatterSim`` for code written for MatterSim v0.1 (EnvDrop, Recurrent-VLN-BERT), on a
v0.2 build: replace ``import MatterSim`` with::

    from pp_r2r.adapters import mattersim_v01 as MatterSim

``MatterSim.Simulator()`` is then a :class:`~pp_r2r.adapters.simulator.SimulatorV01` (the v0.1
API: ``init()``, scalar ``newEpisode``/``makeAction``, one state from ``getState()``) around a
v0.2 ``MatterSim.Simulator``; every other name is the real module's (looked up on first use;
on Python 3.6, which has no module ``__getattr__``, copied here when this module is imported,
where MatterSim is installed).
"""

import sys

from pp_r2r.adapters.simulator import SimulatorV01 as Simulator

__all__ = ["Simulator"]

if sys.version_info < (3, 7):  # pragma: no cover - Python 3.6 only
    try:
        import MatterSim as _real
    except ImportError:
        pass
    else:
        globals().update((k, v) for k, v in vars(_real).items()
                         if not k.startswith("__") and k != "Simulator")


def __getattr__(name: str):
    if name.startswith("__"):
        raise AttributeError(name)
    try:
        import MatterSim
    except ImportError as err:  # tools probing the module's attributes must not fail on it
        raise AttributeError(f"{name}: MatterSim is not installed (make mattersim)") from err
    return getattr(MatterSim, name)
