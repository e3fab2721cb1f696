"""What a benchmark prints, kept: each line goes to stdout at once and, at the end, into the markdown file written
beside the benchmark's JSON results (benchmarks/lambda_limit.py, benchmarks/stiff_default.py)."""
from __future__ import annotations

from pathlib import Path


class Report:
    """The lines printed so far; `say` prints one, `write` writes them all."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def say(self, text: str) -> None:
        print(text, flush=True)
        self.lines.append(text)

    def write(self, path: Path) -> None:
        path.write_text("\n".join(self.lines) + "\n")
