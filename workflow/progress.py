"""The tap counter on stderr: a tqdm bar on a terminal, plain ``taplab:`` lines elsewhere."""

from __future__ import annotations

import sys


class TapBar:
    """Taps done over taps planned, with notes written above the bar.

    Parameters
    ----------
    total
        Taps planned.
    enabled
        ``False``: no bar and no lines (``--quiet``).
    """

    def __init__(self, total: int, enabled: bool = True):
        self.enabled = enabled
        self._bar = None
        if enabled:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="tap", dynamic_ncols=True, file=sys.stderr,
                       disable=None, smoothing=0.1)
            self._bar = None if bar.disable else bar  # not a terminal: lines, no bar

    def update(self, n: int) -> None:
        """Count ``n`` more taps done."""
        if self._bar is not None:
            self._bar.update(n)

    def describe(self, text: str) -> None:
        """What is running now: the bar's label, or a line without a bar."""
        if self._bar is not None:
            self._bar.set_description(text)
        else:
            self.write(text)

    def write(self, text: str) -> None:
        """A line above the bar (or on its own without one), unless the display is off."""
        if self._bar is not None:
            self._bar.write(f"taplab: {text}", file=sys.stderr)
        elif self.enabled:
            print(f"taplab: {text}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
