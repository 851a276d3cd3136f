"""Matplotlib, headless (Agg), and figures as reproducible PNG bytes (no software stamp)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def png_bytes(fig) -> bytes:
    """Encode ``fig`` as PNG and close it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()
