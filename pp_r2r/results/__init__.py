"""What ``pp-r2r eval`` reports beyond one setting's scores, as a paper reports it.

* :mod:`~pp_r2r.results.episodes`: the scored episodes and the scoring loop (per-free
  episodes of per-based ones included).
* :mod:`~pp_r2r.results.subsets`: ``--ids``, the instructions of a subset.
* :mod:`~pp_r2r.results.groups`: ``--by``, scores by the cut's position, the detour's extra
  length, ``K`` or the scan.
* :mod:`~pp_r2r.results.compare`: ``--against``, a paired bootstrap interval of A - B.
* :mod:`~pp_r2r.results.runs`: both settings in one summary, and two predictions files
  compared (they call :mod:`pp_r2r.evaluate`).
* :mod:`~pp_r2r.results.tables` and :mod:`~pp_r2r.results.plot`: the tables and the figure.

The pure modules (subsets, groups, compare, tables) read no files.
"""
