"""``python -m softgrasp record [overrides] out=<folder>``: write a dataset from any capture backend.

The run config is composed exactly as ``python -m softgrasp run`` composes it (the same
overrides: ``capture=sim object=tri_prism n=36 noise=paper ...``); the rig named by
``capture._target_`` is built and entered as a run would, its n views captured (bad
frames retried ``capture.retries`` times, then skipped and left out of the dataset),
and the dataset written atomically (softgrasp/io/dataset.py, docs/formats.md):

- the camera model the rig hands to perception (for the simulator: the calibrated
  model, with its injected calibration error), the grasp plane's height;
- each view's reported pose and image (PNGs in the smallest lossless encoding,
  :data:`softgrasp.io.dataset.PNG_SMALL`; or JPEGs with ``image_format=jpg``);
- the truth when the backend knows it: the cross-section, its corners, the object's
  label (``truth.object``) and height, and the true camera poses (simulator); for an object
  that is not a prism (a frustum, a cone, a bottle) the cross-section is its footprint, and
  ``truth.sections`` its exact section at each height the views were taken at, and ``truth.mesh``
  (``object.obj``) its convex pieces, for physics on replay
  (``capture.heights_mm``: n views at each);
- ``provenance:`` the exact command, the backend, the softgrasp version, the skipped views.

Arguments besides the overrides: ``out=<folder>`` (required; an existing folder must
be empty or a dataset, and a dataset is replaced only with ``overwrite=true``);
``image_format=png`` (default, lossless) or ``image_format=jpg``: the images and backgrounds as
JPEGs, to replay what a compressing camera delivers, of ``jpeg_quality=<1-100>`` (default 95;
about 80 is an MJPG webcam's) and ``jpeg_sampling=422`` (default: a USB webcam's MJPG, half
the horizontal chroma resolution), ``420`` (OpenCV's default, half in both directions) or ``444``.
Errors are one line on stderr and exit code 2.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Sequence

from softgrasp.compose import compose_config

__all__ = ["main", "record"]

USAGE = ("usage: python -m softgrasp record [overrides] out=<folder> [overwrite=true] "
         "[image_format=png|jpg] [jpeg_quality=95] [jpeg_sampling=422|420|444]")
IMAGE_FORMATS = ("png", "jpg")

# printed by --help: plain text, as a terminal shows it (the module docstring is for the code)
_HELP = f"""{USAGE}

Write a dataset (the folder capture=replay reads: docs/formats.md) from any capture backend.

The run config is composed exactly as python -m softgrasp run composes it, from the same
overrides (capture=sim object=tri_prism n=36 noise=paper ...); the rig capture._target_
names is built and entered as a run would, its n views captured (a bad frame retried
capture.retries times, then skipped and left out of the dataset), and the dataset written
atomically:

  - the camera model the rig hands to perception (for the simulator: the calibrated model,
    with its injected calibration error) and the grasp plane's height;
  - each view's reported pose and image (PNGs, lossless; or JPEGs with image_format=jpg);
  - the truth when the backend knows it: the cross-section, its corners, the object's label
    and height, and the true camera poses (the simulator); for an object that is not a prism,
    its footprint and its exact section at each height of the views (truth.sections);
  - provenance: the exact command, the backend, the softgrasp version, the skipped views.

arguments besides the overrides:
  out=FOLDER          required; an existing folder must be empty or a dataset
  overwrite=true      replace an existing dataset (default false)
  image_format=png    png (default, lossless) or jpg: the images and backgrounds as JPEGs,
                      to replay what a compressing camera delivers
  jpeg_quality=Q      1-100 (default 95; an MJPG webcam's is about 80)
  jpeg_sampling=S     422 (default: a USB webcam's MJPG, half the horizontal chroma
                      resolution), 420 (OpenCV's default, half both ways) or 444

examples:
  python -m softgrasp record capture=sim object=tri_prism n=36 noise=paper out=datasets/my_tri
  python -m softgrasp record object=frustum 'capture.heights_mm=[30,60,90]' n=24 out=my_frustum

Bad input prints one error line on stderr and exits with code 2."""


def _parse(argv: list[str]) -> tuple[list[str], Path, bool, str, dict]:
    """(overrides, out, overwrite, image_format, the JPEG's {quality, sampling} given) from the arguments."""
    out, overwrite, rest, fmt, jpeg = None, False, [], "png", {}
    for a in argv:
        if a.startswith("out="):
            out = a[4:]
        elif a.startswith("overwrite="):
            v = a.split("=", 1)[1].lower()
            if v not in ("true", "false"):
                raise ValueError(f"overwrite={a.split('=', 1)[1]}: must be true or false")
            overwrite = v == "true"
        elif a.startswith("image_format="):
            fmt = a.split("=", 1)[1].lower()
            fmt = "jpg" if fmt == "jpeg" else fmt
            if fmt not in IMAGE_FORMATS:
                raise ValueError(f"{a}: must be png or jpg")
        elif a.startswith("jpeg_quality="):
            v = a.split("=", 1)[1]
            if not (v.isdigit() and 1 <= int(v) <= 100):
                raise ValueError(f"{a}: must be an integer from 1 to 100")
            jpeg["jpeg_quality"] = int(v)
        elif a.startswith("jpeg_sampling="):
            v = a.split("=", 1)[1].replace(":", "")
            if v not in ("422", "420", "444"):
                raise ValueError(f"{a}: must be 422, 420 or 444")
            jpeg["jpeg_sampling"] = v
        elif a.startswith("-"):
            raise ValueError(f"unknown option {a!r}; {USAGE}")
        else:
            rest.append(a)
    if not out:
        raise ValueError(f"out=<folder> is required; {USAGE}")
    if jpeg and fmt != "jpg":
        raise ValueError(f"{' and '.join(f'{k}={v}' for k, v in jpeg.items())} need{'s' if len(jpeg) == 1 else ''} "
                         "image_format=jpg")
    return rest, Path(out).expanduser(), overwrite, fmt, jpeg


def record(cfg, out: Path, overwrite: bool = False, progress: bool = True, command: str | None = None,
           image_format: str = "png", jpeg_quality: int = 95, jpeg_sampling: str = "422") -> dict:
    """Capture ``cfg.n`` views with ``cfg.capture``'s rig and write them to ``out``, the images (and
    backgrounds) as PNGs or, with ``image_format="jpg"``, as JPEGs of ``jpeg_quality`` and chroma
    subsampling ``jpeg_sampling`` (``"422"``, ``"420"``, ``"444"``).

    Returns a summary: ``out``, ``views`` (written), ``skipped`` ([(view, error)]),
    ``truth`` (the object label or None), ``seconds``.

    Raises:
        SoftgraspError: a bad config (ConfigError), an existing folder that may not be
            replaced (InputError), a device fault that stops the capture, or no view at all.
    """
    from softgrasp.io.atomic import writable_reason
    from softgrasp.config import validate
    from softgrasp.io.dataset import PNG_SMALL, ViewRecord, _is_dataset, write_dataset
    from softgrasp.errors import InputError, StageError
    from softgrasp.camera.model import build_camera
    from softgrasp.objects import build_object
    from softgrasp.results import softgrasp_version
    from softgrasp.stages.base import RunContext
    from softgrasp.stages.build import build_capture
    from softgrasp.stages.capture import capture_views

    t0 = time.perf_counter()
    if image_format not in ("png", "jpg"):  # before the capture: on a real rig that is minutes of work
        raise ValueError(f"image_format must be png or jpg, got {image_format!r}")
    if not (1 <= int(jpeg_quality) <= 100 and str(jpeg_sampling) in ("422", "420", "444")):
        raise ValueError(f"need jpeg_quality in 1..100 and jpeg_sampling 422, 420 or 444, got {jpeg_quality!r}, "
                         f"{jpeg_sampling!r}")
    validate(cfg)
    out = Path(out)
    why = writable_reason(out, folder=True)
    if why is not None:  # before the capture: on a real rig that is minutes of work
        raise InputError(out, why)
    if out.is_dir() and any(out.iterdir()):
        if not _is_dataset(out):
            raise InputError(out, "exists, is not empty and is not a softgrasp dataset; refusing to overwrite it")
        if not overwrite:
            raise InputError(out, "is already a dataset; pass overwrite=true to replace it")
    capture = build_capture(cfg)
    ctx = RunContext(camera=build_camera(cfg), z_mm=float(cfg.capture.grasp_plane_z_mm), seed=int(cfg.seed),
                     capture=cfg.capture, progress=progress)
    if capture.needs_scene_object:
        ctx.scene_object = build_object(cfg.object)
    rig = capture.build_rig(ctx)
    with rig:
        caps = capture_views(rig, int(cfg.n), int(cfg.capture.retries), progress=progress)
        true = {c.view: rig.true_pose(c.view, c.frame.pose) for c in caps if c.frame}
        true_poses = {v: p.as_tuple() for v, p in true.items()} if all(p is not None for p in true.values()) else None
    kept = [c for c in caps if c.frame is not None]
    skipped = [(c.view, c.error) for c in caps if c.frame is None]
    if not kept:
        raise StageError("capture", "every view was skipped: " + "; ".join(f"view {v}: {e}" for v, e in skipped))
    views = [ViewRecord(c.view, *c.frame.pose.as_tuple(), image=f"images/{c.view:03d}.{image_format}",
                        true_pose=None if true_poses is None else tuple(float(t) for t in true_poses[c.view]))
             for c in kept]
    truth = rig.truth
    sections = None if truth is None or truth.is_prism else _sections(truth, views)
    mesh = None if truth is None or truth.is_prism else _true_mesh(truth)
    provenance = {
        "command": command, "backend": str(cfg.capture._target_), "softgrasp_version": softgrasp_version(),
        "recorded_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "n_planned": int(cfg.n), "seed": int(cfg.seed), "noise": str(cfg.noise.name),
        "skipped": [{"view": int(v), "error": str(e)} for v, e in skipped],
    }
    if cfg.capture.get("heights_mm"):  # n_planned views at each of these heights
        provenance["heights_mm"] = [float(z) for z in cfg.capture.heights_mm]
    if image_format == "jpg":  # lossy: say so (a PNG dataset's provenance is as before)
        provenance["images"] = f"JPEG, quality {int(jpeg_quality)}, chroma 4:{jpeg_sampling[1]}:{jpeg_sampling[2]}"
    if command is None:
        del provenance["command"]
    write_dataset(out, rig.camera_model, float(rig.grasp_plane_z_mm), views, [c.frame.image for c in kept],
                  truth_cross_section_mm=None if truth is None else truth.polygon,
                  truth_object=None if truth is None else truth.name,
                  truth_corners=None if truth is None else [bool(b) for b in truth.corners],
                  truth_height_mm=None if truth is None else float(truth.height_mm),
                  provenance=provenance, png_params=PNG_SMALL, jpeg_quality=int(jpeg_quality),
                  jpeg_sampling=str(jpeg_sampling), truth_sections=sections, truth_mesh=mesh,
                  backgrounds=[c.frame.background for c in kept] if any(c.frame.background is not None for c in kept)
                  else None)
    return {"out": out, "views": len(kept), "skipped": skipped, "truth": None if truth is None else truth.name,
            "seconds": time.perf_counter() - t0}


def _true_mesh(truth) -> list | None:
    """``truth.mesh`` of an object that is not a prism: its convex pieces as triangle meshes (world mm),
    what execute=mujoco simulates; None when it has none."""
    from softgrasp.solids import piece_meshes

    return piece_meshes(truth.solid) or None


def _sections(truth, views) -> list:
    """``truth.sections`` of an object that is not a prism: its exact slice (section and corners) at each
    height the views were taken at (their reported z_mm, grouped as a run groups them), ascending."""
    from softgrasp.io.dataset import TruthSection, height_key

    out = []
    for z in sorted({height_key(v.z_mm) for v in views}):
        s = truth.slice(z)
        out.append(TruthSection(z, s.polygon, [bool(b) for b in s.corners]))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """The ``record`` subcommand; ``argv`` are the arguments after it.  Returns the exit code."""
    from softgrasp.__main__ import _one_line
    from softgrasp.errors import SoftgraspError

    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        print(_HELP)
        return 0
    try:
        overrides, out, overwrite, image_format, jpeg = _parse(argv)
    except ValueError as e:
        print(f"softgrasp: error: {e}", file=sys.stderr)
        return 2
    try:
        cfg = compose_config(overrides)
    except Exception as e:  # noqa: BLE001 - any composition failure is the user's override
        print(f"softgrasp: error: {_one_line(e)}", file=sys.stderr)
        return 2
    command = "python -m softgrasp record " + " ".join(argv)
    try:
        s = record(cfg, out, overwrite=overwrite, progress=sys.stderr.isatty(), command=command,
                   image_format=image_format, **jpeg)
    except SoftgraspError as e:
        print(f"softgrasp: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("softgrasp: error: interrupted by the user", file=sys.stderr)
        return 130
    for v, err in s["skipped"]:
        print(f"softgrasp: warning: view {v} skipped: {err}", file=sys.stderr)
    truth = f"truth: {s['truth']}" if s["truth"] else "no truth"
    print(f"softgrasp: wrote {s['out']} ({s['views']} views, {len(s['skipped'])} skipped, {truth}) "
          f"in {s['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
