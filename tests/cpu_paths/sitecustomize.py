"""Put on ``PYTHONPATH`` by ``make test-cpu-paths``: every Python process of the test run (pytest,
its workers, the CLI subprocesses the tests start) imports this at start-up.

``VS_LIGHTNING_TEST_ORT_OPT=0``: ONNX Runtime sessions run with graph optimisations off
(``ORT_DISABLE_ALL``: no operator fusion, no NCHWc layout rewrite), so the ONNX graphs' float
sums run in another order, as they may on another CPU or ONNX Runtime build. The setting is
applied when ``onnxruntime`` is first imported (an import hook), so a process that never uses
it pays nothing.
"""
from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys

if os.environ.get("VS_LIGHTNING_TEST_ORT_OPT", "1") == "0":

    class _PatchOrt(importlib.abc.MetaPathFinder, importlib.abc.Loader):
        """Finds ``onnxruntime`` through the other finders, runs it, then wraps SessionOptions."""

        def find_spec(self, name, path=None, target=None):
            if name != "onnxruntime":
                return None
            sys.meta_path.remove(self)  # one patch; the real finders locate the package
            try:
                spec = importlib.util.find_spec(name)
            finally:
                sys.meta_path.insert(0, self)
            if spec is None:
                return None
            self._real = spec.loader
            spec.loader = self
            return spec

        def create_module(self, spec):
            return self._real.create_module(spec)

        def exec_module(self, module):
            self._real.exec_module(module)
            base = module.SessionOptions

            class SessionOptions(base):  # the pybind class takes a Python subclass
                def __init__(self, *args, **kwargs):
                    super().__init__(*args, **kwargs)
                    self.graph_optimization_level = module.GraphOptimizationLevel.ORT_DISABLE_ALL

            module.SessionOptions = SessionOptions

    sys.meta_path.insert(0, _PatchOrt())
