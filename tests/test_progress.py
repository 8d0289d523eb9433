"""Progress output (common/progress.py): a tqdm bar on a terminal, a few plain lines elsewhere,
nothing when disabled; `python -m runtime.simulate` under a real pseudo-terminal and piped."""
from __future__ import annotations

import io
import os
import select
import subprocess
import sys

import pytest
from conftest import REPO

from common.progress import Progress, mode


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_mode_follows_the_stream():
    assert mode(Terminal()) == "bar"
    assert mode(io.StringIO()) == "lines"
    assert mode(Terminal(), enabled=False) == "off"


def test_plain_lines_one_per_tenth_without_carriage_returns():
    out = io.StringIO()
    with Progress(50.0, "simulate", unit="s", stream=out, min_interval=0.0, fmt=".2f") as bar:
        for k in range(1, 501):
            bar.update_to(0.1 * k, lambda: "1.50x real time")
    lines = out.getvalue().splitlines()
    assert len(lines) == 10 and "\r" not in out.getvalue()
    assert lines[0].startswith("simulate: 5.00 / 50.00 s ( 10 %)") and lines[0].endswith("1.50x real time")
    assert lines[-1].startswith("simulate: 50.00 / 50.00 s (100 %)")


def test_plain_lines_are_rate_limited():
    out = io.StringIO()
    with Progress(100, "figures", stream=out, min_interval=3600.0) as bar:
        for _ in range(100):
            bar.update()
    assert out.getvalue() == ""  # a fast job prints no progress lines at all


def test_unknown_total_counts():
    out = io.StringIO()
    bar = Progress(None, "poincare", unit="return maps", stream=out, min_interval=0.0)
    bar.update()
    bar.update()
    bar.close(final="done")
    lines = out.getvalue().splitlines()
    assert len(lines) == 3 and lines[2] == "poincare: done"
    assert lines[0].startswith("poincare: 1 return maps, ") and lines[1].startswith("poincare: 2 return maps, ")


def test_terminal_bar_and_disabled():
    tty = Terminal()
    with Progress(10, "gaits", unit="iterations", stream=tty) as bar:
        bar.update_to(10, lambda: "violation 1e-9")
    text = tty.getvalue()
    assert "\r" in text and "100%|" in text and "violation 1e-9" in text
    off = Terminal()
    with Progress(10, "gaits", stream=off, enabled=False) as bar:
        bar.update_to(10)
    assert off.getvalue() == ""


def test_write_is_a_print_above_the_bar(capsys):
    tty = Terminal()
    with Progress(10, "design", stream=tty) as bar:
        bar.write("rho = 0.4")
    assert "rho = 0.4\n" in tty.getvalue()
    with Progress(10, "design", stream=io.StringIO()) as bar:
        bar.write("rho = 0.5")
    assert capsys.readouterr().out == "rho = 0.5\n"


# ------------------------------------------------------------------ the simulate CLI
SIMULATE = [sys.executable, "-m", "runtime.simulate", "--scenario", "dog", "--duration", "0.5", "--no-animate"]


def run_in_pty(cmd: list[str], timeout: float = 120.0) -> str:
    """Output of `cmd` with stdin, stdout and stderr on a pseudo-terminal of 120 x 40."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    p = subprocess.Popen(cmd, stdin=slave, stdout=slave, stderr=slave, cwd=REPO, close_fds=True)
    os.close(slave)
    out = b""
    try:
        while True:
            ready, _, _ = select.select([master], [], [], timeout)
            if not ready:
                break
            try:
                data = os.read(master, 65536)
            except OSError:  # the child closed the terminal
                break
            if not data:
                break
            out += data
    finally:
        os.close(master)
        p.wait(timeout=timeout)
    assert p.returncode == 0, out.decode(errors="replace")[-2000:]
    return out.decode(errors="replace")


@pytest.mark.skipif(sys.platform == "win32", reason="needs a POSIX pseudo-terminal")
def test_simulate_shows_a_bar_on_a_terminal_and_none_when_piped(tmp_path):
    text = run_in_pty([*SIMULATE, "--out", str(tmp_path / "tty")])
    assert "simulate: 100%|" in text and "0.50/0.50 s" in text and "x real time" in text
    assert "status: ok" in text

    piped = subprocess.run([*SIMULATE, "--out", str(tmp_path / "pipe")], cwd=REPO, capture_output=True, text=True,
                           timeout=120)
    assert piped.returncode == 0, piped.stderr
    both = piped.stdout + piped.stderr
    assert "status: ok" in piped.stdout
    assert "\r" not in both and "%|" not in both  # no bar in a log
    assert len([ln for ln in both.splitlines() if ln.startswith("simulate:")]) <= 10  # at most a line per tenth

    quiet = run_in_pty([*SIMULATE, "--out", str(tmp_path / "quiet"), "--quiet"])
    assert "simulate:" not in quiet and "status: ok" in quiet
