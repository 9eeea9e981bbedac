"""``python -m softgrasp calibrate <image folder> board=8x6 square_mm=42 ...``: the calibration CLI.

Parses the arguments, detects the chessboard in every image of the folder (with a
progress bar on a terminal), fits the camera (:mod:`softgrasp.camera.calibration`),
writes the camera file (:mod:`softgrasp.camera.files`) and its report PNG, and prints
what the fit found.  Errors are one ``softgrasp: error:`` line on stderr and exit code 2.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Sequence

from scipy.stats import chi2
from tqdm import tqdm

from softgrasp.camera.calibration import (
    DEFAULT_FIX, DEFAULT_MIRROR, MIRRORS, CalibrationResult, Detection, calibrate_detections, detect_corners,
    flags_from_fix, list_images,
)
from softgrasp.camera.files import write_camera_file
from softgrasp.errors import InputError, SoftgraspError
from softgrasp.io.atomic import writable_reason
from softgrasp.io.dataset import resolve_dataset

__all__ = ["main", "write_report_plot"]

_USAGE = ("usage: python -m softgrasp calibrate <image folder> board=8x6 square_mm=42 "
          "[out=camera.yaml] [mirror=catadioptric|parabolic|free] [fix=skew[,k1,k2,p1,p2,xi,gamma,center]]")

# printed by --help: plain text, as a terminal shows it
_HELP = f"""{_USAGE}

Calibrate an omnidirectional camera (the unified Mei model) from chessboard images.

arguments:
  <image folder>   the images (png, jpg, bmp, tif, pgm, ppm), or the name of a
                   folder under the repository's datasets/
  board=COLSxROWS  inner corners of the chessboard (default 8x6: a 9x7-square board)
  square_mm=MM     side of one square in mm (default 42)
  out=FILE         the camera file to write (default camera.yaml); the report
                   plot goes next to it (camera.yaml: camera_report.png)
  mirror=TYPE      bounds of xi: catadioptric 0 <= xi <= 1 (default),
                   parabolic xi = 1, free 0 <= xi <= 1.5
  fix=NAMES        comma-separated parameters held fixed (default skew; known:
                   skew, k1, k2, p1, p2, xi, gamma, center)

Bad input prints one error line on stderr and exits with code 2."""


def _parse_args(argv: Sequence[str]) -> dict:
    """The options as values: folder, board (cols, rows), square_mm, out, fix, mirror; ValueError when bad."""
    folder, opts = _split_args(argv)
    return {"folder": folder, "board": _parse_board(opts["board"]), "square_mm": _parse_square(opts["square_mm"]),
            "out": opts["out"], "fix": _parse_fix(opts["fix"]), "mirror": _parse_mirror(opts["mirror"])}


def _split_args(argv: Sequence[str]) -> tuple[str, dict[str, str]]:
    """The one image folder and the ``key=value`` options (as text, defaults filled in)."""
    folder = None
    opts = {"board": "8x6", "square_mm": "42", "out": "camera.yaml", "fix": ",".join(DEFAULT_FIX),
            "mirror": DEFAULT_MIRROR}
    for a in argv:
        if "=" in a:
            k, v = a.split("=", 1)
            k = k.strip().lstrip("+")  # a Hydra-style +key=value is taken as key=value
            if k not in opts:
                raise ValueError(f"unknown option {k!r}; {_USAGE}")
            opts[k] = v.strip()
        elif folder is None:
            folder = a
        else:
            raise ValueError(f"more than one image folder given ({folder!r}, {a!r}); {_USAGE}")
    if folder is None:
        raise ValueError(f"no image folder given; {_USAGE}")
    return folder, opts


def _parse_board(text: str) -> tuple[int, int]:
    """``board=COLSxROWS`` as (cols, rows) inner corners, each at least 3."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise ValueError(f"board={text!r}: give inner corners as COLSxROWS, e.g. board=8x6")
    board = (int(m.group(1)), int(m.group(2)))
    if min(board) < 3:
        raise ValueError(f"board={text!r}: need at least 3 inner corners each way")
    return board


def _parse_square(text: str) -> float:
    """``square_mm=`` as a positive finite length, mm."""
    try:
        square = float(text)
    except ValueError:
        raise ValueError(f"square_mm={text!r}: not a number") from None
    if not (math.isfinite(square) and square > 0):
        raise ValueError(f"square_mm={text!r}: must be a positive length in mm")
    return square


def _parse_fix(text: str) -> tuple[str, ...]:
    """``fix=a,b,...`` as parameter names, each a key of FIX_FLAGS."""
    fix = tuple(s for s in (x.strip() for x in text.split(",")) if s)
    flags_from_fix(fix)  # validates the names
    return fix


def _parse_mirror(text: str) -> str:
    """``mirror=`` as a key of MIRRORS (case-insensitive)."""
    mirror = text.lower()
    if mirror not in MIRRORS:
        raise ValueError(f"mirror={text!r}: give one of {', '.join(MIRRORS)} "
                         f"(catadioptric: 0 <= xi <= 1; parabolic: xi = 1; free: 0 <= xi <= 1.5)")
    return mirror


def _image_folder(name: str) -> Path:
    """The folder as given, or else a folder of that name under the repository's datasets/."""
    folder = Path(name)
    if not folder.exists():
        try:
            folder = resolve_dataset(name)
        except InputError:
            raise InputError(name, "no such folder") from None
    return folder


def _detect_all(files: Sequence[Path], board: tuple[int, int]) -> list[Detection]:
    """The corners of every image, with a progress bar on a terminal (~0.35 s an image at 1280×1024)."""
    return [detect_corners(p, board) for p in tqdm(list(files), desc="corners", unit="image",
                                                    disable=not sys.stderr.isatty(), leave=False)]


def write_report_plot(path: str | Path, result: CalibrationResult) -> Path:
    """The calibration's report PNG (softgrasp.viz.plots.calibration_plot) at ``path``."""
    from softgrasp.viz.plots import calibration_plot

    sup = result.xi_support
    calibration_plot(Path(path), result.per_image_rms_px, [r.path for r in result.rejected],
                     [] if sup is None else sup.profile, result.camera.xi, result.xi_bounds,
                     (result.camera.xi, result.camera.xi) if sup is None else (sup.lo, sup.hi), result.rms_px)
    return Path(path)


def _report(result: CalibrationResult, out: Path) -> str:
    """What the fit found, as the lines printed after a calibration."""
    cam = result.camera
    n = len(result.images)
    lines = [f"calibrated {len(result.used)} of {n} images (board {result.board[0]}x{result.board[1]}, "
             f"{result.square_mm:g} mm squares; fixed: {', '.join(result.fixed) or 'none'})",
             f"RMS reprojection error: {result.rms_px:.3f} px",
             "per-image RMS (px):"]
    lines += [f"  {Path(p).name:<28} {e:.3f}" for p, e in result.per_image_rms_px.items()]
    if result.rejected:
        lines.append("rejected:")
        lines += [f"  {Path(r.path).name:<28} {r.reason}" for r in result.rejected]
    lines.append(f"camera: fx={cam.fx:.2f} fy={cam.fy:.2f} cx={cam.cx:.2f} cy={cam.cy:.2f} "
                 f"xi={cam.xi:.4f} D=[{', '.join(f'{x:.5f}' for x in cam.dist)}] "
                 f"size={cam.width}x{cam.height}")
    lines += _xi_lines(result)
    lines.append(f"wrote {out}")
    return "\n".join(lines)


def _xi_lines(result: CalibrationResult) -> list[str]:
    """What the fit says about ξ, in words: the bound, and the range the images support."""
    lo, hi = result.xi_bounds
    if lo == hi:
        head = f"xi held at {lo:g} (mirror={result.mirror})" if "xi" not in result.fixed else f"xi held at {result.camera.xi:g} (fix=xi)"
    elif result.xi_at_bound:
        head = f"xi on its bound {result.camera.xi:g} (mirror={result.mirror}: {lo:g} <= xi <= {hi:g})"
    else:
        head = f"xi fitted within mirror={result.mirror}'s bounds {lo:g}..{hi:g}"
    out = [head]
    sup = result.xi_support
    if sup is not None:
        rng = (f"{'<= ' if sup.lo_open else ''}{sup.lo:.3f}" + " .. " + f"{sup.hi:.3f}{' or more' if sup.hi_open else ''}")
        out.append(f"xi supported by these images: {rng} ({sup.level:.0%}, profile of the fit; best {sup.best_xi:.3f}); "
                   "along that range the focal length and k1 trade off with xi and the pixel-to-ray mapping stays the same")
        close = [(x, d) for x, d in sup.minima if d < chi2.ppf(sup.level, 1)]
        if len(close) > 1:
            out.append("the profile has " + str(len(close)) + " minima the images do not choose between: "
                       + ", ".join(f"xi {x:.3f} (delta chi2 {d:.2f})" for x, d in close)
                       + "; which one a fit ends in depends on its start and on the corner detector: "
                         "take the supported range as the result, not one xi")
        if sup.hi < lo - 1e-9 or sup.lo > hi + 1e-9:
            out.append(f"warning: the images exclude xi in [{lo:g}, {hi:g}]: this is not a mirror={result.mirror} "
                       "camera as modelled (try mirror=free)")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``calibrate`` subcommand; argv are the arguments after it.  Returns the exit code.

    ``-h`` / ``--help`` prints the usage and returns 0.  Bad input (no folder, no
    images, a board spec not like 8x6, fewer than 3 usable views, ...) prints one
    ``error:`` line on stderr and returns 2.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(_HELP)
        return 0
    try:
        args = _parse_args(argv)
        files = list_images(_image_folder(args["folder"]))
        why = writable_reason(args["out"])
        if why is not None:  # before the fit, not after it
            raise InputError(f"out={args['out']}", why)
        # the board and square were checked by _parse_args, as calibrate_images would
        result = calibrate_detections(_detect_all(files, args["board"]), args["board"], args["square_mm"],
                                      fixed=args["fix"], mirror=args["mirror"])
        out = write_camera_file(args["out"], result)
        plot = write_report_plot(out.with_name(out.stem + "_report.png"), result)
    except (SoftgraspError, ValueError, OSError) as e:
        print(f"softgrasp: error: {e}", file=sys.stderr)
        return 2
    print(_report(result, out))
    print(f"wrote {plot} (per-image errors, the profile of the fit along xi)")
    return 0


if __name__ == "__main__":  # python -m softgrasp.tools.calibrate <folder> board=8x6 ...
    raise SystemExit(main())
