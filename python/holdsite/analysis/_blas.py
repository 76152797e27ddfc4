"""NumPy's OpenBLAS on one thread for the experiments (a shared machine, small matrices)."""

from __future__ import annotations

import numpy as np


class single_thread_blas:
    """Context manager: OpenBLAS (NumPy's) on one thread, so every method runs on one core and a
    busy shared machine does not make BLAS wait for a descheduled helper thread. Does nothing
    when NumPy's BLAS is not a recognisable OpenBLAS; ``threads`` says what was in force."""

    _names = (("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
              ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
              ("openblas_set_num_threads", "openblas_get_num_threads"))

    def __init__(self):
        self.threads = None
        self._set = self._get = None
        self._old = None
        try:
            import ctypes
            import glob
            import os

            libs = glob.glob(os.path.join(os.path.dirname(np.__file__) + ".libs", "*openblas*"))
            for path in libs:
                lib = ctypes.CDLL(path)
                for set_name, get_name in self._names:
                    if hasattr(lib, set_name) and hasattr(lib, get_name):
                        self._set, self._get = getattr(lib, set_name), getattr(lib, get_name)
                        break
                if self._set:
                    break
        except OSError:
            pass

    def __enter__(self):
        if self._set:
            self._old = int(self._get())
            self._set(1)
            self.threads = int(self._get())
        return self

    def __exit__(self, *exc):
        if self._set and self._old:
            self._set(self._old)
        return False
