"""Host layer: persistence of the DTC memory image in a file, written atomically.

``Nvm(path, cal)``:

- ``load() -> (state, status)`` at start: reads the file, checks it with ``dtc.from_image`` (magic, size,
  layout, codes, CRC-32). A missing file is ``IMG_EMPTY`` (first start); a corrupt or foreign one is reported
  (``status``, ``load_message``, a warning in the log), moved aside to ``<path>.bad`` for inspection, and a
  fresh memory is returned. It never raises for bad content; an unreadable path (permissions) is reported the
  same way.
  A leftover ``<path>.tmp`` (a write cut short) is removed: the previous complete image is still in ``path``.
- ``save(state)``: write the image to ``<path>.tmp``, ``fsync``, ``os.replace`` over ``path``, ``fsync`` the
  directory. A crash at any point leaves either the old or the new complete image.
- ``save_if_changed(state)``: ``save`` when ``state.generation`` differs from the last generation written
  (call it after each ``dtc.report`` / cycle / clear event, or from a host thread); returns True if written.
- ``close(state)``: final ``save`` at shutdown if the bytes differ (mode 06 results, which do not bump the
  generation, are stored here).

Write errors (disk full, read-only) are counted in ``write_errors`` / ``last_error`` and returned as False;
the monitor keeps running with its memory in RAM.

``write_atomic(path, data)`` is that write (tmp, fsync, replace, directory fsync) on its own; ``LearnedNvm``
uses it for the learned values of the model-based detector and the fault estimator
(firmware_py/core/learned_image.py) in ``<path>.learn`` next to the DTC image: ``load() -> (values or None,
status)`` (a corrupt, foreign or out-of-range image is reported, moved aside to ``.learn.bad`` and ignored: the
detectors re-learn; an image of the earlier layout, or with the estimator's values of another calibration, gives
the model-based values with its status, reported, and the estimator re-learns), ``save(values)`` when the values
differ from the last written ones.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from idlemon.firmware.core import dtc, learned_image

log = logging.getLogger(__name__)


def write_atomic(path: Path, data: bytes) -> OSError | None:
    """Write data to ``<path>.tmp``, fsync, replace ``path``, fsync the directory; the error, or None."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError as exc:
        return exc
    return None


def _read_image(path: Path, tmp: Path) -> tuple[bytes, OSError | None]:
    """An image's bytes (b"" when there is none yet), after removing a write cut short (the previous complete
    image is still in path); (b"", the error) when it cannot be read."""
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass
    try:
        return path.read_bytes(), None
    except FileNotFoundError:
        return b"", None
    except OSError as exc:
        return b"", exc


def _set_aside(path: Path, bad: Path, message: str) -> None:
    """A rejected image: say why and move it aside for inspection (best effort; never raises)."""
    log.warning(message)
    try:
        os.replace(path, bad)
    except OSError:
        pass


class Nvm:
    """``to_image(state) -> bytes`` and ``from_image(data, cal) -> (state, status)``: the image codec (default the
    Python core's ``dtc.to_image`` / ``dtc.from_image``; the C core's host passes the C code's)."""

    def __init__(self, path, cal: dtc.DtcCal, to_image=None, from_image=None):
        self.to_image = to_image if to_image is not None else dtc.to_image
        self.from_image = from_image if from_image is not None else dtc.from_image
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.bad = self.path.with_name(self.path.name + ".bad")
        self.cal = cal
        self.written_generation: int | None = None
        self.written_image: bytes | None = None
        self.writes = 0
        self.write_errors = 0
        self.last_error: OSError | None = None
        self.load_status: int | None = None
        self.load_message = ""

    def load(self) -> tuple[dtc.DtcState, int]:
        data, exc = _read_image(self.path, self.tmp)
        if exc is not None:
            self.load_status = dtc.IMG_EMPTY
            self.load_message = f"cannot read {self.path}: {exc.strerror}; starting with an empty DTC memory"
            log.warning(self.load_message)
            return dtc.init(self.cal), dtc.IMG_EMPTY
        st, status = self.from_image(data, self.cal)
        self.load_status = status
        if status == dtc.IMG_OK:
            self.load_message = f"DTC memory loaded from {self.path} (generation {st.generation})"
            self.written_generation, self.written_image = st.generation, data
        elif status == dtc.IMG_EMPTY:
            self.load_message = f"no DTC memory image at {self.path}: starting empty"
        else:
            self.load_message = (
                f"DTC memory image {self.path} rejected ({dtc.IMG_STATUS_NAMES[status]}, "
                f"{len(data)} bytes): starting empty, the file is kept as {self.bad}"
            )
            _set_aside(self.path, self.bad, self.load_message)
        return st, status

    def save(self, st: dtc.DtcState) -> bool:
        img = self.to_image(st)
        exc = write_atomic(self.path, img)
        if exc is not None:
            self.write_errors += 1
            self.last_error = exc
            log.warning("cannot write DTC memory image %s: %s", self.path, exc)
            return False
        self.writes += 1
        self.written_generation, self.written_image = st.generation, img
        return True

    def save_if_changed(self, st: dtc.DtcState) -> bool:
        if st.generation == self.written_generation:
            return False
        return self.save(st)

    def close(self, st: dtc.DtcState) -> bool:
        if self.written_image == self.to_image(st):
            return False
        return self.save(st)


class LearnedNvm:
    """The learned values' image file (see the module doc); never raises for bad content or I/O errors."""

    def __init__(self, path):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.bad = self.path.with_name(self.path.name + ".bad")
        self.written_image: bytes | None = None
        self.captures = 0
        self.writes = 0
        self.write_errors = 0
        self.last_error: OSError | None = None
        self.load_status: int | None = None
        self.load_message = ""

    def load(self):
        """(values, IMG_OK) or (None, status): nothing usable, the detector re-learns."""
        data, exc = _read_image(self.path, self.tmp)
        if exc is not None:
            self.load_status = learned_image.IMG_EMPTY
            self.load_message = f"cannot read {self.path}: {exc.strerror}; learned values start empty (re-learn)"
            log.warning(self.load_message)
            return None, self.load_status
        vals, status = learned_image.from_image(data)
        self.load_status = status
        if status in learned_image.LOADED:
            self.captures = learned_image.captures(data)
            self.written_image = data
            self.load_message = f"learned values loaded from {self.path} (written {self.captures} times)"
            if status != learned_image.IMG_OK:  # the model-based ones; the estimator's start empty
                self.load_message += (f"; {learned_image.IMG_STATUS_NAMES[status]}: the fault estimator re-learns "
                                      "(the file is rewritten in the current layout at the next save)")
                log.warning(self.load_message)
            return vals, status
        if status == learned_image.IMG_EMPTY:
            self.load_message = f"no learned values at {self.path}: the detector learns from scratch"
        else:
            self.load_message = (
                f"learned values {self.path} rejected ({learned_image.IMG_STATUS_NAMES[status]}, {len(data)} "
                f"bytes): ignored, the detector re-learns; the file is kept as {self.bad}"
            )
            _set_aside(self.path, self.bad, self.load_message)
        return None, status

    def save(self, values) -> bool:
        """Write the image if the values differ from the last ones written; True if written."""
        if learned_image.to_image(values, self.captures) == self.written_image:
            return False
        img = learned_image.to_image(values, self.captures + 1)
        exc = write_atomic(self.path, img)
        if exc is not None:
            self.write_errors += 1
            self.last_error = exc
            log.warning("cannot write learned values %s: %s", self.path, exc)
            return False
        self.writes += 1
        self.captures += 1
        self.written_image = img
        return True
