"""Shared command line of the examples: --out DIR (default: ./out next to this file), --steps N, --mode."""

from __future__ import annotations

import argparse
from pathlib import Path

HERE = Path(__file__).resolve().parent


def parser(description: str, mode: str = "geometric") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--out", default=str(HERE / "out"), help="output folder (default: examples/out)")
    p.add_argument("--steps", type=int, default=None, help="control steps (default: the scenario's)")
    p.add_argument("--mode", default=mode, choices=["geometric", "image"], help="measurements")
    return p
