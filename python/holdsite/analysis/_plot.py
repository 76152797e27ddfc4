"""matplotlib with the non-interactive Agg backend, chosen before pyplot is imported."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt"]
