"""The command line's progress line: one line on a terminal's stderr, redrawn in place.

Imports nothing from vbikit (the ``cli`` layer uses it; the runs it reports on take plain callbacks).
The rule, the same for every command: the line is drawn only when the stream is a terminal and the
command was not given ``--quiet``, and only once the run has lasted :data:`AFTER` seconds (a short run
stays silent); it ends with a newline. Nothing of it goes to stdout, which carries ``--json``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import threading
import time

__all__ = ["AFTER", "Progress", "hms", "on_terminal"]

#: Seconds after its start before a run's progress line first shows.
AFTER = 2.0


def on_terminal(stream) -> bool:
    """Whether ``stream`` is a terminal (``isatty()``; False for a stream without it or a closed one).

    Parameters
    ----------
    stream : file-like

    Returns
    -------
    bool
    """
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def hms(s) -> str:
    """A duration as ``"42 s"``, ``"3 min 05 s"`` or ``"1 h 02 min"`` (``"?"`` when unknown).

    Parameters
    ----------
    s : float or None
        Seconds.

    Returns
    -------
    str
    """
    if s is None or not s == s or s in (float("inf"), -float("inf")):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class Progress:
    """A progress line: label, stage, bar, done/total, percent, elapsed and time left, a detail.

    Use it as a context manager (or call :meth:`close`): the line, if it was shown, is finished with a
    newline, also when the run fails or is interrupted.

    Parameters
    ----------
    label : str
        What runs (``"optimize"``, ``"study"``).
    total : int, optional
        Units of work; without it the line shows the stage and the elapsed time only.
    unit : str
        Name of a unit of work (``"iterations"``, ``"cases"``).
    stream : file-like, optional
        Default ``sys.stderr``.
    quiet : bool
        Draw nothing (``--quiet``) and drop :meth:`write` lines too.
    after : float, optional
        Seconds from the start before the line first shows (default :data:`AFTER`).
    clock : callable, optional
        Seconds, monotonic (default ``time.monotonic``; tests inject one).
    tick : float
        Seconds between redraws by a background thread, which keeps the elapsed time current while a
        compiled call runs (the kernels release the GIL); 0: redraw on updates only.
    eta : bool
        Show the time left (from the rate since the first update; off for uneven stages).
    """

    def __init__(self, label: str, total: int | None = None, unit: str = "", stream=None, quiet: bool = False,
                 after: float | None = None, clock=None, tick: float = 1.0, eta: bool = True):
        self.label, self.total, self.unit, self.eta = label, total, unit, eta
        self.stream = sys.stderr if stream is None else stream
        self.enabled = not quiet and on_terminal(self.stream)
        self.quiet = quiet
        self.after = AFTER if after is None else float(after)
        self.clock = time.monotonic if clock is None else clock
        self.start = self.clock()
        self.done: int | None = None
        self.stage = ""
        self.detail = ""
        self.shown = False  # the line is on the terminal now
        self._drawn = False  # drawn at least once (then it is finished with a newline)
        self._closed = False
        self._base = None  # (time, done) of the first update: the rate excludes start-up and compilation
        self._width = 0
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread = None
        if self.enabled and tick > 0:
            self._thread = threading.Thread(target=self._run, args=(float(tick),), daemon=True,
                                            name="vbikit-progress")
            self._thread.start()

    # -------------------------------------------------------------- updates

    def update(self, done: int | None = None, total: int | None = None, stage: str | None = None,
               detail: str | None = None) -> None:
        """Record progress and redraw (once the run has lasted ``after`` s).

        Parameters
        ----------
        done : int, optional
            Units done so far.
        total : int, optional
            A new total.
        stage : str, optional
            What runs now.
        detail : str, optional
            Text after the numbers (e.g. the best fitness).
        """
        with self._lock:
            now = self.clock()
            if total is not None:
                self.total = total
            if done is not None:
                if self._base is None:
                    self._base = (now, done)
                self.done = done
            if stage is not None:
                self.stage = stage
            if detail is not None:
                self.detail = detail
            self._draw(now)

    @contextlib.contextmanager
    def paused(self):
        """Erase the line while the caller writes whole lines to the terminal (a warning, a log line);
        the next update or tick draws it again below them.

        Yields
        ------
        None
        """
        with self._lock:
            if self.shown:
                self.stream.write("\r" + " " * self._width + "\r")
                self.stream.flush()
                self.shown, self._width = False, 0
            yield

    def write(self, line: str) -> None:
        """A log line above the progress line (written off a terminal too; dropped when quiet).

        Parameters
        ----------
        line : str
        """
        if self.quiet:
            return
        with self._lock:
            was = self.shown
            with self.paused():
                self.stream.write(line + "\n")
                self.stream.flush()
            if was:
                self._draw(self.clock(), force=True)

    def close(self) -> None:
        """Stop redrawing; a line that was shown is drawn a last time and ended with a newline."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            if self._drawn and not self._closed:
                self._draw(self.clock(), force=True)
                self.stream.write("\n")
                self.stream.flush()
            self.shown, self._closed = False, True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # -------------------------------------------------------------- drawing

    def _run(self, tick: float) -> None:
        while not self._stop.wait(tick):
            with self._lock:
                if not self._stop.is_set():
                    self._draw(self.clock())

    def _draw(self, now: float, force: bool = False) -> None:
        if not self.enabled or self._closed or (not force and now - self.start < self.after):
            return
        cols = _columns(self.stream) - 1  # never the last column: a wrapped line cannot be redrawn in place
        for compact in (0, 1, 2):  # a narrow terminal: without the bar, then shorter, then cut
            text = self.render(now, compact)
            if len(text) <= cols:
                break
        text = text if len(text) <= cols else text[:max(cols - 3, 0)] + "..."
        try:
            self.stream.write("\r" + text + " " * max(self._width - len(text), 0))
            self.stream.flush()
        except (OSError, ValueError):  # a closed or broken stderr: no line rather than a traceback from a thread
            self.enabled = False
            return
        self._width = len(text)
        self.shown = self._drawn = True

    def render(self, now: float | None = None, compact: int = 0) -> str:
        """The line as drawn now (without the carriage return).

        Parameters
        ----------
        now : float, optional
            The clock's time (default: now).
        compact : int
            0: everything; 1: without the bar; 2: also without the unit, times shorter.

        Returns
        -------
        str
        """
        now = self.clock() if now is None else now
        el = now - self.start
        parts = [f"{self.label}: {self.stage}" if self.stage else self.label]
        done = 0 if self.done is None else self.done  # before the first unit: 0 done
        if self.total:
            f = min(max(done / self.total, 0.0), 1.0)
            w = 12
            bar = f"[{'#' * int(w * f)}{'.' * (w - int(w * f))}] " if compact < 1 else ""
            unit = f" {self.unit}" if self.unit and compact < 2 else ""
            parts.append(f"{bar}{done}/{self.total}{unit} {100 * f:3.0f}%")
        times = f"elapsed {hms(el)}" if compact < 2 else hms(el)
        if self.eta and self.total and done < self.total:
            t0, d0 = self._base if self._base is not None else (now, done)
            rate = (done - d0) / (now - t0) if done > d0 and now > t0 else 0.0
            left = hms((self.total - done) / rate) if rate > 0 else "?"
            times += f", left {left}" if compact < 2 else f" ({left} left)"
        parts.append(times)
        if self.detail:
            parts.append(self.detail)
        return "  ".join(parts)


def _columns(stream) -> int:
    """The stream's terminal width; else ``COLUMNS`` or 80 (``shutil.get_terminal_size``)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns or 80
    except (AttributeError, ValueError, OSError):
        return shutil.get_terminal_size().columns or 80
