"""``holdsite calibrate``: both cameras' two-plane models, as a real cell makes them.

The hand holds the dot target (on its bracket, ``[calibration] mount`` from the fingertips) at
the two calibration planes over each bin of an empty cell; the controller asks for a picture at
each pose and takes the dots' robot-frame positions from the robot's own reported position and
the mount, never from the sim. The result is a calibration file (calibration_file.hpp: each
bin's model, its residuals in px and mm, the camera it belongs to as the cell publishes it in
camera_info_t, the date), written atomically, which ``holdsite run`` and ``holdsited`` load
through ``[calibration] file``.

    >>> from holdsite.calibration import calibrate
    >>> cal = calibrate(seed=0, out="results/calibration/calibration.txt")
    >>> cal["cameras"][0]["residual_px"]
"""

from __future__ import annotations

import os
import pathlib
import tempfile

from . import _core

DEFAULT_PATH = "results/calibration/calibration.txt"
# One calibration file per kind of camera: a depth camera is another camera (its fingerprint
# differs), calibrated in its own infrared image.
DEFAULT_PATHS = {"intensity": DEFAULT_PATH, "depth": "results/calibration/calibration_depth.txt"}
MAX_RESIDUAL_PX = _core.MAX_CALIBRATION_RESIDUAL_PX
# Message budget of a calibration: four poses and the way home take some thousands of messages.
_MAX_MESSAGES = 2_000_000


def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate both cameras on the empty cell, the hand holding the dot target",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=None, metavar="FILE",
                   help=f"calibration file to write; default {DEFAULT_PATH} ({DEFAULT_PATHS['depth']} with --camera depth)")
    p.add_argument("--config", metavar="CELL.toml", help="controller configuration ([calibration]: planes, target, mount)")
    p.add_argument("--camera", choices=tuple(DEFAULT_PATHS), default=None,
                   help="the cameras to calibrate: intensity (default) or depth (in its infrared image); also the config's [camera] kind")
    p.add_argument("--seed", type=int, default=0, help="seed of the cell (sensor noise); default 0")
    p.set_defaults(func=_cli)


def _cli(args) -> int:
    from .harness import camera_of, camera_params, with_camera

    text = pathlib.Path(args.config).read_text() if args.config else ""
    text = with_camera(text, args.camera, source=args.config or "config")
    args.out = args.out or DEFAULT_PATHS[camera_of(text)]
    cal = calibrate(seed=args.seed, config=text, config_source=args.config or "config", out=args.out,
                    cell_params=camera_params(text))
    for b, cam in zip("AB", cal["cameras"]):
        w, h = cam["image_size"]
        print(f"camera {b}: {w}x{h}, pose {cam['pose_fingerprint']}, residual plane 0 {cam['residual_px'][0]:.3f} px "
              f"({cam['residual_mm'][0]:.3f} mm), plane 1 {cam['residual_px'][1]:.3f} px ({cam['residual_mm'][1]:.3f} mm)")
    print(f"calibration written to {args.out}")
    return 0


def write_atomically(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file in the same folder and os.replace:
    a reader (holdsited starting meanwhile) sees the old file or the new one, never half of one."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def calibrate(seed: int = 0, *, config: str = "", config_source: str = "config", cell=None, image_size: int | None = None,
              cell_params=None, out: str | os.PathLike | None = None) -> dict:
    """Calibrates both cameras of ``cell`` (default: a new empty Cell(seed)) with the hand holding
    the target, the controller configured by ``config`` (its ``[calibration] file`` is ignored:
    this makes one). Returns ``{"text", "date", "cameras": [{"image_size", "pose_fingerprint",
    "residual_px", "residual_mm", "model"}, ...]}``; writes ``text`` to ``out`` atomically if given.
    Raises RuntimeError with the controller's reason when the calibration fails."""
    from .harness import Session, camera_params, config_text
    from .sim import Cell

    if cell is None:
        params = {**camera_params(config), **(cell_params or {})}
        params.setdefault("hand", _core.hand_of(config, config_source))  # the controller refuses another
        cell = Cell(seed=seed, parts=None, image_size=image_size, params=params)
    text = config_text(config, extra={"calibration": {"file": ""}})
    s = Session(seed=seed, parts={}, config=text, config_source=config_source, cell=cell, record="(?!)", keep_images=1)
    c = s.controller
    sent = 0
    while not (c.camera(0).valid and c.camera(1).valid):
        if s.finished or c.stats()["failure"]:
            raise RuntimeError(f"calibration failed: {c.stats()['failure'] or c.error or 'the session ended first'}")
        n = s.step(1000)
        sent += n
        if n == 0 or sent > _MAX_MESSAGES:
            raise RuntimeError(f"calibration stalled after {sent} messages (controller error: {c.error or 'none'})")
    cal_text = c.calibration_text()
    if out is not None:
        write_atomically(out, cal_text)
    result = _parse(cal_text)
    result["text"] = cal_text
    return result


def _parse(text: str) -> dict:
    # Through the C++ reader, so that what is returned is what holdsited would load.
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "calibration.txt")
        pathlib.Path(p).write_text(text)
        return _core.read_calibration_file(p)


def read(path: str | os.PathLike) -> dict:
    """A calibration file, checked (format, residual bound); ValueError naming the file otherwise."""
    return _core.read_calibration_file(str(path))


def check_for_cell(path: str | os.PathLike, cell) -> None:
    """Refuses (ValueError naming the file and what differs) a calibration file that was not made
    for ``cell``'s cameras: their image size and the pose fingerprint each publishes."""
    read(path)
    for b, name in enumerate("AB"):
        why = _core.calibration_mismatch(str(path), b, cell.image_size, cell.image_size, cell.camera_fingerprint(name))
        if why:
            raise ValueError(f"[calibration] file {path}: {why}; calibrate again (holdsite calibrate)")
