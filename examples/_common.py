"""Shared command line of the examples: --out DIR (default: ./out next to this file), --steps N, --mode."""

from __future__ import annotations

import argparse
from pathlib import Path

from qpservo._validation import positive_int

HERE = Path(__file__).resolve().parent


def parser(description: str, mode: str = "geometric", steps: int | None = None,
           mode_help: str = "measurements", raw_description: bool = False) -> argparse.ArgumentParser:
    """The examples' parser; ``steps``: the example's own default (else the scenario's), ``mode_help``:
    what --mode does in the example, ``raw_description``: print the description as written."""
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter
                                if raw_description else argparse.HelpFormatter)
    p.add_argument("--out", default=str(HERE / "out"), help="output folder (default: examples/out)")
    p.add_argument("--steps", type=positive_int, default=steps,
                   help="control steps (default: the scenario's)" if steps is None else f"control steps (default {steps})")
    p.add_argument("--mode", default=mode, choices=["geometric", "image"], help=f"{mode_help} (default: {mode})")
    return p


def save_figure(fig, path: Path, title: str, dpi: int = 90) -> Path:
    """Grid every axis of ``fig``, title it, write it to ``path`` (its folder made) and close it."""
    import matplotlib.pyplot as plt

    for ax in fig.axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
