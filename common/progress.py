"""Progress output of the long commands (simulate, gaits, output design, Poincare, sweeps, figures).

    with Progress(50.0, "simulate", unit="s") as bar:
        bar.update_to(12.5, lambda: "1.52x real time")

On a terminal it is a tqdm bar; otherwise (CI, logs, pipes) plain lines, one per tenth of the
total and at most one every `min_interval` wall seconds (one every `min_interval` when the
total is unknown); `enabled=False` prints nothing.  Everything goes to stderr, so that stdout
keeps only results (`python -m runtime.poincare --json > out.json` stays valid JSON).

It lives in `codegen` (the lower layer) because `codegen.gaits` needs it and codegen never
imports `runtime`; the runtime imports it from here.
"""
from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

REFRESH = 0.2  # s of wall time between redraws of the terminal bar


def mode(stream: TextIO | None = None, enabled: bool = True) -> str:
    """'bar' on a terminal, 'lines' elsewhere, 'off' when disabled."""
    if not enabled:
        return "off"
    stream = stream or sys.stderr
    isatty = getattr(stream, "isatty", None)
    return "bar" if isatty is not None and isatty() else "lines"


class Progress:
    """A progress display over `total` units (None: unknown total, a counter).

    `update_to` / `update` are cheap between redraws (one clock read), so a hot loop may call
    them often; `postfix` is a callable evaluated only when something is drawn."""

    def __init__(self, total: float | None, desc: str, unit: str = "it", enabled: bool = True,
                 stream: TextIO | None = None, min_interval: float = 10.0, leave: bool = True,
                 fmt: str = "g") -> None:
        self.stream = stream or sys.stderr
        self.mode = mode(self.stream, enabled)
        self.total, self.desc, self.unit, self.fmt = total, desc, unit, fmt
        self.min_interval = min_interval
        self.n = 0.0
        self.t0 = time.perf_counter()
        self._last_draw = -float("inf")
        self._next_step = 1  # next tenth of the total that prints a line
        self._last_line = self.t0
        self._postfix: Callable[[], str] | None = None
        self._bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            n = "{n:" + fmt + "}"
            bar_format = ("{l_bar}{bar}| " + n + "/{total:" + fmt + "} " + unit + " [{elapsed}<{remaining}{postfix}]"
                          if total is not None else "{desc}: " + n + " " + unit + " [{elapsed}{postfix}]")
            self._bar = tqdm(total=total, desc=desc, file=self.stream, leave=leave, dynamic_ncols=True,
                             bar_format=bar_format, mininterval=REFRESH, smoothing=0.1)

    # ------------------------------------------------------------------ updates
    def update(self, k: float = 1, postfix: Callable[[], str] | None = None) -> None:
        self.update_to(self.n + k, postfix)

    def update_to(self, n: float, postfix: Callable[[], str] | None = None) -> None:
        """Set the progress to n units (postfix: a callable giving extra text, e.g. a rate)."""
        self.n = n
        if postfix is not None:
            self._postfix = postfix
        if self.mode == "bar":
            now = time.perf_counter()
            if now - self._last_draw >= REFRESH:
                self._last_draw = now
                self._draw_bar()
        elif self.mode == "lines":
            self._maybe_line()

    def write(self, text: str) -> None:
        """print(text) to stdout, above the bar when there is one (a result line, shown in every mode)."""
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, flush=True)

    def close(self, final: str | None = None) -> None:
        """Finish the display; `final`: a last line (plain mode) / bar text (terminal)."""
        if self.mode == "bar" and self._bar is not None:
            self._draw_bar()
            self._bar.close()
            self._bar = None
        if final and self.mode != "off":
            print(f"{self.desc}: {final}", file=self.stream, flush=True)

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ drawing
    def _extra(self) -> str:
        return self._postfix() if self._postfix is not None else ""

    def _draw_bar(self) -> None:
        b = self._bar
        b.n = self.n if self.total is None else min(self.n, self.total)
        extra = self._extra()
        b.postfix = extra  # tqdm puts ", " before a non-empty postfix
        b.refresh()

    def _maybe_line(self) -> None:
        now = time.perf_counter()
        if now - self._last_line < self.min_interval:
            return
        if self.total:
            step = int(10 * self.n / self.total)
            if step < self._next_step:
                return
            self._next_step = step + 1
        self._last_line = now
        print(self.line(now), file=self.stream, flush=True)

    def line(self, now: float | None = None) -> str:
        """The plain-text state: 'desc: n / total unit (p %), wall s[, postfix]'."""
        wall = (now or time.perf_counter()) - self.t0
        n = format(self.n, self.fmt)
        text = f"{self.desc}: {n}"
        if self.total:
            text += f" / {format(self.total, self.fmt)} {self.unit} ({100 * self.n / self.total:3.0f} %)"
        else:
            text += f" {self.unit}"
        text += f", {wall:.0f} s wall"
        extra = self._extra()
        return text + (f", {extra}" if extra else "")
