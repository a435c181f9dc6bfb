"""The servo benchmark (``python evaluate.py``): :mod:`.evaluate` (episodes, metrics, the
per-episode cache, resume) and :mod:`.results` (a benchmark directory's layout and its results
table). Its figures are :mod:`vs_lightning.viz.benchmark`; the diagnostic beside it is
:mod:`vs_lightning.servo.contraction`."""
