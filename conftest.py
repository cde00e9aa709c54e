"""pytest set-up for the doctests of ``pp_r2r`` (``--doctest-modules``)."""

import importlib.util

# The training modules import torch at module level; where the ``train`` extra is not
# installed their doctests cannot be collected (tests/test_train.py skips on its own).
if importlib.util.find_spec("torch") is None:
    collect_ignore = [
        "pp_r2r/train/model.py",
        "pp_r2r/train/losses.py",
        "pp_r2r/train/rollout.py",
    ]
