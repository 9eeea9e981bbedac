"""Fuzzing every input a user can hand in, with seeded random corruptions.

dataset.yaml, poses.csv, the images' PNG bytes, the camera file and config overrides
(in-process through compose + validate + build, a sample of them through whole runs,
and a sample through the CLI).  Every case must end in a clear error (a
SoftgraspError subclass; for the CLI exit code 2, one line on stderr, no traceback)
or a correct result — never a hang, another exception type, or a half-written
output.  Each test prints how many cases it tried.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from softgrasp.camera.files import read_camera_file
from softgrasp.camera.model import CameraModel
from softgrasp.config import validate
from softgrasp.io.dataset import Dataset, ViewRecord, read_dataset, write_dataset
from softgrasp.errors import ConfigError, SoftgraspError
from softgrasp.objects import build_object
from softgrasp.pipeline import build_camera, run_pipeline

from .conftest import compose_cfg

W, H = 64, 48
CASE_TIMEOUT_S = 20
# SOFTGRASP_FUZZ_SCALE=k runs k times as many cases (other seeds too) for a longer hunt
SCALE = max(1, int(os.environ.get("SOFTGRASP_FUZZ_SCALE", "1")))
COUNTS: dict[str, int] = {}


class Hang(BaseException):
    """A case ran past CASE_TIMEOUT_S."""


@contextlib.contextmanager
def time_limit(seconds: int = CASE_TIMEOUT_S):
    def on_alarm(signum, frame):
        raise Hang(f"no answer after {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def report(name: str, outcomes: dict[str, int]) -> None:
    n = sum(outcomes.values())
    COUNTS[name] = n
    print(f"\nfuzz {name}: {n} cases: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()))
          + f" (all inputs so far: {sum(COUNTS.values())})")


# ------------------------------------------------------------ corruptions
GARBAGE_SCALARS = ["nan", ".nan", "-.inf", ".inf", "1e999", "-1", "0", "-0.0", "1e-320", "1e308", "abc", "''",
                   "null", "~", "true", "no", "[]", "{}", "[1, 2]", "[[1, 2], [3]]", "0x1F", "1_000", "!!binary aGk=",
                   "!!python/object/apply:os.system ['echo pwned']", "&a 1", "*a", "'\u00e9\u4e2d\U0001f600'",
                   "12345678901234567890123456789", "\"\\x00\"", "[.nan, 1]", "{a: [1, {b: 2}]}"]
GARBAGE_VALUES = [None, True, False, "", "abc", -1, 0, 1, 3.5, -1e308, 1e308, float("nan"), float("inf"),
                  [], {}, [1, 2], [[1, 2], [3, 4]], [[0, 0], [0, 0], [0, 0]], [["a", "b"]], {"x": 1},
                  10**30, "1e3", [1e-300, 1e300], list(range(50))]


def mutate_text(rng: random.Random, text: str) -> str:
    """One or a few random text-level corruptions."""
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        op = rng.randrange(9)
        lines = text.splitlines(keepends=True) or [""]
        if op == 0 and text:  # flip a byte (as text: a random character)
            i = rng.randrange(len(text))
            text = text[:i] + chr(rng.choice([0, 9, 10, 13, 34, 39, 44, 58, 91, 123, 35, 38, 42, 0xFEFF,
                                               rng.randrange(32, 127)])) + text[i + 1:]
        elif op == 1:  # truncate
            text = text[:rng.randrange(len(text) + 1)]
        elif op == 2:  # drop a line
            del lines[rng.randrange(len(lines))]
            text = "".join(lines)
        elif op == 3:  # repeat a line
            i = rng.randrange(len(lines))
            lines.insert(i, lines[i])
            text = "".join(lines)
        elif op == 4:  # replace the value after a ':' or a ',' with garbage
            seps = [i for i, c in enumerate(text) if c in ":,"]
            if seps:
                i = rng.choice(seps)
                j = min([k for k in (text.find("\n", i), text.find(",", i + 1)) if k >= 0], default=len(text))
                text = text[:i + 1] + " " + rng.choice(GARBAGE_SCALARS) + text[j:]
        elif op == 5:  # swap two lines
            if len(lines) > 1:
                i, j = rng.sample(range(len(lines)), 2)
                lines[i], lines[j] = lines[j], lines[i]
                text = "".join(lines)
        elif op == 6:  # insert a stray line
            i = rng.randrange(len(lines) + 1)
            lines.insert(i, rng.choice(["\t\n", "---\n", "...\n", "%YAML 1.1\n", "? x\n", "- 1\n", ",,,\n",
                                        "\"unterminated\n", "x: [1, 2\n", "\x00\n", "view,view\n"]))
            text = "".join(lines)
        elif op == 7:  # Windows line ends or a BOM
            text = rng.choice(["\ufeff" + text, text.replace("\n", "\r\n"), text.replace("\n", "\r")])
        else:  # indentation damage
            i = rng.randrange(len(lines))
            lines[i] = rng.choice(["  ", "\t", " "]) + lines[i] if rng.random() < 0.5 else lines[i].lstrip()
            text = "".join(lines)
    return text


def _paths(tree, prefix=()):
    yield prefix
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _paths(v, prefix + (i,))


def mutate_tree(rng: random.Random, tree):
    """A copy of a YAML document with one node deleted, replaced or grown."""
    tree = json.loads(json.dumps(tree))
    path = rng.choice([p for p in _paths(tree) if p])
    parent = tree
    for k in path[:-1]:
        parent = parent[k]
    key = path[-1]
    op = rng.randrange(4)
    if op == 0:
        del parent[key]
    elif op == 1:
        parent[key] = rng.choice(GARBAGE_VALUES)
    elif op == 2 and isinstance(parent, dict):
        parent[rng.choice(["extra", "K", "xi", "D", "truth", "format", 7])] = rng.choice(GARBAGE_VALUES)
    else:
        v = parent[key]
        parent[key] = -v if isinstance(v, (int, float)) and not isinstance(v, bool) else [v, v]
    return tree


def mutate_png(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    op = rng.randrange(8)
    if op == 0:  # flip bits anywhere
        for _ in range(rng.choice([1, 2, 8])):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    elif op == 1:  # flip a bit in the header or IHDR (size, depth, colour type)
        i = rng.randrange(min(33, len(b)))
        b[i] ^= 1 << rng.randrange(8)
    elif op == 2:  # truncate
        b = b[:rng.randrange(len(b))]
    elif op == 3:  # garbage appended
        b += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
    elif op == 4:  # zero a run of bytes
        i = rng.randrange(len(b))
        b[i:i + rng.randrange(1, 64)] = bytes(min(64, len(b) - i))
    elif op == 5:  # another image format or kind of PNG
        img = np.random.default_rng(rng.randrange(1 << 30)).integers(0, 256, (H, W, 3), dtype=np.uint8)
        kind = rng.randrange(6)
        if kind == 0:
            b = bytearray(cv2.imencode(".jpg", img)[1].tobytes())
        elif kind == 1:
            b = bytearray(cv2.imencode(".png", img[..., 0])[1].tobytes())  # grey
        elif kind == 2:
            b = bytearray(cv2.imencode(".png", img.astype(np.uint16) * 257)[1].tobytes())  # 16-bit
        elif kind == 3:
            b = bytearray(cv2.imencode(".png", np.dstack([img, img[..., :1]]))[1].tobytes())  # alpha
        elif kind == 4:
            b = bytearray(cv2.imencode(".png", img[:-1])[1].tobytes())  # one row short
        else:
            b = bytearray(cv2.imencode(".png", img)[1].tobytes())  # a good image
    elif op == 6:  # shuffle chunks after the signature
        body = bytes(b[8:])
        k = rng.randrange(1, max(2, len(body)))
        b = b[:8] + body[k:] + body[:k]
    else:  # empty or text
        b = bytearray(rng.choice([b"", b"not a png at all\n", b"\x89PNG\r\n\x1a\n"]))
    return bytes(b)


# --------------------------------------------------------------- fixtures
def _camera() -> CameraModel:
    return CameraModel(width=W, height=H, fx=20.5, fy=20.25, cx=31.75, cy=23.5, xi=0.95,
                       dist=(0.01, -0.002, 1e-4, -2e-4))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("fuzz") / "ds"
    rng = np.random.default_rng(5)
    views = [ViewRecord(i, 200.0 * np.cos(i), 200.0 * np.sin(i), 69.0, 10.0 * i, f"images/{i:03d}.png")
             for i in range(3)]
    imgs = [rng.integers(0, 256, (H, W, 3), dtype=np.uint8) for _ in range(3)]
    write_dataset(root, _camera(), 69.0, views, imgs, truth_cross_section_mm=[[0, 0], [60, 0], [0, 60]],
                  truth_object="tri_prism", truth_corners=[True, True, True])
    return root


@pytest.fixture
def work(pristine, tmp_path) -> Path:
    root = tmp_path / "ds"
    shutil.copytree(pristine, root)
    return root


def check_dataset(d: Dataset) -> None:
    """What a dataset that loads must be."""
    assert isinstance(d, Dataset) and len(d) >= 1
    d.camera.validate()
    assert np.isfinite(d.grasp_plane_z_mm) and d.grasp_plane_z_mm > 0
    for i, v in enumerate(d.views):
        assert all(np.isfinite([v.x_mm, v.y_mm, v.z_mm, v.yaw_deg]))
        img = d.load_image(i)
        assert img.dtype == np.uint8 and img.shape == (d.camera.height, d.camera.width, 3)
    if d.truth_cross_section_mm is not None:
        xs = np.asarray(d.truth_cross_section_mm)
        assert xs.ndim == 2 and xs.shape[1] == 2 and np.all(np.isfinite(xs))


def classify(outcomes: dict, bugs: list, what: str, attempt, ok: str, refused: str,
             seconds: int = CASE_TIMEOUT_S) -> None:
    """Run ``attempt()``: count ``ok`` when it returns, ``refused`` on a SoftgraspError (a
    clean refusal); anything else, or a hang, is a bug."""
    try:
        with time_limit(seconds):
            attempt()
        outcomes[ok] = outcomes.get(ok, 0) + 1
    except SoftgraspError:
        outcomes[refused] = outcomes.get(refused, 0) + 1
    except Hang as e:
        bugs.append(f"{what}: hang: {e}")
    except Exception as e:  # noqa: BLE001 - the point of the test
        bugs.append(f"{what}: {type(e).__name__}: {e}")


def try_read(root: Path, outcomes: dict, bugs: list, what: str) -> None:
    try:
        with time_limit():
            d = read_dataset(root)
    except SoftgraspError:
        outcomes["refused"] = outcomes.get("refused", 0) + 1
        return
    except Hang as e:
        bugs.append(f"{what}: hang: {e}")
        return
    except Exception as e:  # noqa: BLE001 - the point of the test
        bugs.append(f"{what}: {type(e).__name__}: {e}")
        return
    try:
        check_dataset(d)
    except Exception as e:  # noqa: BLE001
        bugs.append(f"{what}: loaded but wrong: {type(e).__name__}: {e}")
        return
    outcomes["loaded"] = outcomes.get("loaded", 0) + 1


# ------------------------------------------------------------------ tests
def test_fuzz_dataset_yaml(work):
    p = work / "dataset.yaml"
    good = p.read_text()
    doc = yaml.safe_load(good)
    rng, outcomes, bugs = random.Random(1 + 1000 * (SCALE - 1)), {}, []
    for case in range(120 * SCALE):
        text = mutate_text(rng, good) if case % 2 else yaml.safe_dump(mutate_tree(rng, doc), sort_keys=False)
        p.write_text(text, encoding="utf-8")
        try_read(work, outcomes, bugs, f"dataset.yaml case {case}: {text[:300]!r}")
    p.write_bytes(b"\xff\xfe\x00 not utf-8")
    try_read(work, outcomes, bugs, "dataset.yaml: not UTF-8")
    report("dataset.yaml", outcomes)
    assert not bugs, "\n".join(bugs)


def test_fuzz_poses_csv(work):
    p = work / "poses.csv"
    good = p.read_text()
    rng, outcomes, bugs = random.Random(2 + 1000 * (SCALE - 1)), {}, []
    for case in range(120 * SCALE):
        if case % 3 == 0:  # one cell of a row replaced
            rows = [r.split(",") for r in good.splitlines()]
            i, j = rng.randrange(len(rows)), rng.randrange(len(rows[0]))
            rows[i][j] = rng.choice(["", "nan", "inf", "-1", "1e400", "x", "0x10", " 3 ", "+1", "1.5", "2",
                                     "\"1,2\"", "images/../../etc/passwd", "/abs.png", "C:\\x.png",
                                     "images/000.png", "images/nope.png", "images", "\x00", "١٢"])
            text = "\n".join(",".join(r) for r in rows) + "\n"
        else:
            text = mutate_text(rng, good)
        p.write_text(text, encoding="utf-8")
        try_read(work, outcomes, bugs, f"poses.csv case {case}: {text[:300]!r}")
    for raw in (b"\xff\xfe\x00\x01", b"\x00" * 20, b"view,x_mm\n" + b"1," * 100000):
        p.write_bytes(raw)
        try_read(work, outcomes, bugs, f"poses.csv bytes {raw[:20]!r}")
    report("poses.csv", outcomes)
    assert not bugs, "\n".join(bugs)


def test_fuzz_images(work):
    img = work / "images" / "001.png"
    good = img.read_bytes()
    rng, outcomes, bugs = random.Random(3 + 1000 * (SCALE - 1)), {}, []
    for case in range(100 * SCALE):
        img.write_bytes(mutate_png(rng, good))
        try_read(work, outcomes, bugs, f"image case {case}")
    img.write_bytes(good)
    (work / "images" / "001.png").unlink()
    (work / "images" / "001.png").mkdir()  # a folder where the image should be
    try_read(work, outcomes, bugs, "image is a folder")
    report("images", outcomes)
    assert not bugs, "\n".join(bugs)


def test_fuzz_camera_file(tmp_path):
    p = tmp_path / "camera.yaml"
    doc = {"camera": _camera().to_dict(), "calibration": {"rms_px": 0.3}}
    good = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    rng, outcomes, bugs = random.Random(4 + 1000 * (SCALE - 1)), {}, []
    for case in range(100 * SCALE):
        text = mutate_text(rng, good) if case % 2 else yaml.safe_dump(mutate_tree(rng, doc), sort_keys=False)
        p.write_text(text, encoding="utf-8")
        what = f"camera file case {case}: {text[:300]!r}"

        def load():
            cam = read_camera_file(p)
            cam.validate()
            ray = cam.lift(np.array([[cam.cx + 3.0, cam.cy - 2.0]]))
            assert np.all(np.isfinite(ray)) and np.all(np.isfinite(cam.project(ray)))

        classify(outcomes, bugs, what, load, "loaded", "refused")
    for bad in (tmp_path / "nope.yaml", tmp_path):
        try:
            read_camera_file(bad)
            bugs.append(f"{bad}: loaded")
        except SoftgraspError:
            outcomes["refused"] += 1
        except Exception as e:  # noqa: BLE001
            bugs.append(f"{bad}: {type(e).__name__}: {e}")
    report("camera file", outcomes)
    assert not bugs, "\n".join(bugs)


# ---------------------------------------------------------------- config
_KEYS = None


def _leaf_keys() -> list[tuple[str, object]]:
    global _KEYS
    if _KEYS is None:
        from omegaconf import OmegaConf

        tree = OmegaConf.to_container(compose_cfg([]), resolve=False)
        out = []

        def walk(node, prefix):
            if isinstance(node, dict):
                for k, v in node.items():
                    walk(v, f"{prefix}.{k}" if prefix else str(k))
            else:
                out.append((prefix, node))

        walk(tree, "")
        _KEYS = [(k, v) for k, v in out if not k.startswith("capture._target_")]
    return _KEYS


OVERRIDE_VALUES = ["-1", "0", "1", "2", "3", "0.5", "1e309", "-1e309", "nan", "inf", "-inf", "abc", "null", "true",
                   "[]", "[1,2]", "[[0,0],[1,0]]", "[[0,0],[50,0],[25,40]]", "[[0,0],[1,1],[2,2]]", "{a:1}", "''",
                   "1e-300", "1000000", "3601", "-0.0", "${k1}", "${nosuch}", "'x y'", "[a,b]", "[0.0,0.0,0.0]",
                   "[1e9,1e9]", "[-5,5]", "4000", "360", "361", "face_center", "fixed", "dryrun", "mujoco",
                   "binary", "crossing", "elliptic"]
STRUCTURAL = ["object=nosuch", "noise=nosuch", "object=circle", "object=ellipse", "object=pentagon",
              "object=half_cylinder", "noise=heavy", "pipeline=oracle", "perception=oracle", "+newkey=1", "~k1", "k1", "=1", "k1==1",
              "object.pose=1", "object.colour=1", "camera.file=/nonexistent.yaml", "capture.dataset=nope",
              "n=abc", "object.vertices_mm=[[0,0],[10,0]]", "object.kind=triangle", "hydra.job.name=x"]


NUMERIC_VALUES = ["-1", "0", "1", "2", "3", "0.5", "1e309", "-1e309", "nan", "inf", "-inf", "1e-300", "1000000",
                  "3601", "-0.0", "4000", "360", "361", "1e9", "-200", "0.001", "${k1}", "${nosuch}"]


def _random_overrides(rng: random.Random) -> list[str]:
    """1-3 overrides: mostly a value of the key's own type (so validate and the stages see it)."""
    keys = _leaf_keys()
    out = []
    for _ in range(rng.choice([1, 1, 2, 3])):
        if rng.random() < 0.15:
            out.append(rng.choice(STRUCTURAL))
            continue
        k, default = rng.choice(keys)
        if rng.random() < 0.05:
            k = k[:-1] + "x"  # a misspelt key
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        pool = NUMERIC_VALUES if numeric and rng.random() < 0.8 else OVERRIDE_VALUES
        out.append(f"{k}={rng.choice(pool)}")
    return out


def _check_config(overrides: list[str]):
    """compose → validate → build: 'compose' (refused by Hydra), 'config' (ConfigError), or the cfg."""
    try:
        cfg = compose_cfg(overrides)
    except Exception:  # noqa: BLE001 - the CLI's precheck turns any composition failure into one line
        return "compose", None
    validate(cfg)  # ConfigError (a SoftgraspError) or pass; anything else is a bug
    _build(cfg)
    build_object(cfg.object)
    return "valid", cfg


def _build(cfg) -> None:
    """What a run does before its first stage: the camera, and every stage built (each checks its keys)."""
    from softgrasp.stages.base import RunContext
    from softgrasp.stages.build import build_pipeline

    ctx = RunContext(camera=build_camera(cfg), z_mm=float(cfg.capture.grasp_plane_z_mm), seed=int(cfg.seed))
    build_pipeline(cfg, ctx)


@pytest.mark.slow
def test_fuzz_config_overrides(tmp_path):
    rng, outcomes, bugs = random.Random(6 + 1000 * (SCALE - 1)), {}, []
    runnable = []
    for case in range(120 * SCALE):
        over = _random_overrides(rng)
        try:
            with time_limit():
                kind, cfg = _check_config(over)
        except SoftgraspError:
            kind = "refused"
        except Hang as e:
            bugs.append(f"{over}: hang: {e}")
            continue
        except Exception as e:  # noqa: BLE001
            bugs.append(f"{over}: {type(e).__name__}: {e}")
            continue
        outcomes[kind] = outcomes.get(kind, 0) + 1
        if kind == "valid":
            runnable.append(over)
    # a sample of the valid ones through whole runs (few views, no MuJoCo, no images): each ends
    # ok or failed with a SoftgraspError, and always with a complete result.json
    for i, over in enumerate(runnable[:6 * SCALE]):
        # the run is a dry run: the MuJoCo stage's keys (checked above, when it was built) do not apply
        keep = [o for o in over if not o.split("=")[0] in ("n", "execute", "recording.images")
                and not o.split("=")[0].lstrip("+~").startswith("execute.")]
        run_dir = tmp_path / f"run{i}"
        what = f"run {keep}"

        def run(keep=keep, run_dir=run_dir):
            res = run_pipeline(compose_cfg(keep + ["n=4", "execute=dryrun", "recording.images=false"]), run_dir,
                               progress=False)
            assert res["status"] == "ok"

        classify(outcomes, bugs, what, run, "run ok", "run failed cleanly", seconds=60)
        if (run_dir / "result.json").exists():
            json.loads((run_dir / "result.json").read_text())  # whole, parseable
            assert not [f for f in run_dir.iterdir() if f.name.endswith(".tmp")]
    report("config overrides", outcomes)
    assert not bugs, "\n".join(bugs)


CLI_CASES = [["k2=-1"], ["object=nosuch"], ["object=polygon", "object.vertices_mm=[[0,0],[10,0]]"],
             ["k1=${nosuch}"], ["camera.file=/nonexistent.yaml"]]


@pytest.mark.slow
@pytest.mark.parametrize("over", CLI_CASES, ids=lambda o: " ".join(o))
def test_fuzz_cli_sample(tmp_path, over):
    """A sample through `python -m softgrasp run`: exit 2, one line on stderr, no traceback."""
    p = subprocess.run([sys.executable, "-m", "softgrasp", "run", *over, "n=4", "execute=dryrun",
                        f"hydra.run.dir={tmp_path}/run"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("capture")]
    COUNTS[f"cli {over}"] = 1
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and lines[0].startswith("softgrasp: error: ") and "Traceback" not in p.stderr, p.stderr
    res = tmp_path / "run" / "result.json"
    if res.exists():
        assert json.loads(res.read_text())["status"] == "failed"


@pytest.mark.parametrize("over,key", [(["k1=${nosuch}"], "k1"), (["object.pose.y_mm=${nosuch}"], "object.pose.y_mm"),
                                      (["object.name=???"], "object.name")])
@pytest.mark.slow
def test_bad_interpolation_is_a_config_error(over, key):
    """Regression (found by this fuzzing): an override that does not resolve used to escape validate
    as omegaconf's InterpolationKeyError, a traceback from the CLI; now it is a ConfigError naming the key."""
    with pytest.raises(ConfigError) as ei:
        validate(compose_cfg(over))
    assert ei.value.key == key


@pytest.mark.parametrize("key", ["yaw_deg", "x_mm"])
def test_infinite_pose_is_one_clean_config_error(key):
    """Regression (found by this fuzzing): object.pose.yaw_deg=-inf took cos(-inf) (a RuntimeWarning
    on stderr, an error under -W error) before the finiteness check refused it."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ConfigError, match="object.pose"):
            build_object(compose_cfg([f"object.pose.{key}=-inf"]).object)


@pytest.mark.parametrize("over,key", [
    (["~k1"], "k1"),  # was omegaconf's ConfigKeyError from validate
    (["object.color_bgr=[[0,0],[1,1],[2,2]]"], "object.color_bgr"),  # was a TypeError in build_object
    (["camera.image_size=[[0,0],[1,1],[2,2]]"], "camera.image_size"),  # was a TypeError in build_camera
    (["camera.skew=1e9"], "camera"),  # was a RuntimeWarning (cast of inf) deep in a run
    (["scan.window_px=1000000"], "scan.window_px"),  # was a scan that never ended
    (["scan.window_px=-1e309"], "scan.window_px"),  # was an OverflowError in the scan
    (["scan.merge_gap_deg=-1"], "scan.merge_gap_deg"),
    (["perception.scan.merge_gap_deg=-1"], "scan.merge_gap_deg"),  # the old spelling, translated
])
@pytest.mark.slow
def test_overrides_the_fuzzing_broke_are_config_errors(over, key):
    """Regressions found by SOFTGRASP_FUZZ_SCALE=8: each is now refused by validate or by the stage
    it configures when the run builds it (before the capture), naming the key."""
    with pytest.raises(ConfigError) as ei:
        cfg = compose_cfg(over)
        validate(cfg)
        _build(cfg)
    assert ei.value.key == key


def test_zz_fuzz_total():
    total = sum(COUNTS.values())
    print(f"\nfuzz: {total} cases in all ({', '.join(f'{k}: {v}' for k, v in COUNTS.items())})")


@pytest.mark.slow
def test_fuzz_keys_script_on_the_keys_issue_14_named(tmp_path):
    """scripts/fuzz_keys.py (every numeric key at 0, -0, -1, 1e9, 1e-9, nan, inf through a whole run; the
    full pass takes about an hour) on the keys issue 14 found unbounded: no traceback, no run over
    60 s, no missing result.json, every refusal one line."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("fuzz_keys", Path(__file__).parents[1] / "scripts" / "fuzz_keys.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    keys = "seed,noise.blur_sigma_px,segment.open_px,grasp.grid,scan.samples,execute.hold_s,execute.timestep_s"
    assert mod.main(["--keys", keys, "--values=-1,1e9", "--cli", "1", "--out", str(tmp_path / "f.jsonl")]) == 0
    lines = (tmp_path / "f.jsonl").read_text().splitlines()
    COUNTS["fuzz_keys sample"] = len(lines)
    assert len(lines) == 7 * 2


# ------------------------------------------------------------------ sweeps (issue 14: the sweep half)
def _launcher(target: str, **keys):
    from omegaconf import OmegaConf

    base = {"joblib": {"_target_": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher",
                       "n_jobs": -1, "verbose": 0, "timeout": None, "batch_size": "1", "pre_dispatch": "2*n_jobs"},
            "local": {"_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher",
                      "timeout_min": 20, "cpus_per_task": 1, "gpus_per_node": None, "tasks_per_node": 1,
                      "mem_gb": 2, "nodes": 1},
            "slurm": {"_target_": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher",
                      "timeout_min": 20, "cpus_per_task": 1, "gpus_per_node": None, "tasks_per_node": 1,
                      "mem_gb": 2, "nodes": 1, "array_parallelism": 64, "max_num_timeout": 0}}[target]
    return OmegaConf.create({**base, **keys})


# each exact case scripts/fuzz_sweeps.py found: a launcher's traceback and no table (n_jobs=0,
# batch_size=0, timeout=1e-9; submitit's tasks_per_node=0, nodes=2, timeout_min=0), a process per
# unit asked for (n_jobs=1e9), or every run started twice (tasks_per_node=2)
@pytest.mark.parametrize("target,key,value", [
    ("joblib", "n_jobs", 0), ("joblib", "n_jobs", 1_000_000_000), ("joblib", "n_jobs", -3),
    ("joblib", "batch_size", 0), ("joblib", "batch_size", "0"), ("joblib", "batch_size", -1),
    ("joblib", "batch_size", "nan"), ("joblib", "timeout", 1e-9), ("joblib", "timeout", 0.0),
    ("joblib", "timeout", -1.0), ("joblib", "timeout", float("nan")), ("joblib", "timeout", float("inf")),
    ("local", "timeout_min", 0), ("local", "timeout_min", -1), ("local", "tasks_per_node", 0),
    ("local", "tasks_per_node", 2), ("local", "tasks_per_node", 1_000_000_000), ("local", "nodes", 0),
    ("local", "nodes", 2), ("local", "cpus_per_task", 0), ("local", "mem_gb", 0), ("local", "mem_gb", -1),
    ("slurm", "nodes", 2), ("slurm", "array_parallelism", 0), ("slurm", "max_num_timeout", -1),
])
def test_launcher_keys_out_of_bounds_are_config_errors_naming_the_key(target, key, value):
    from softgrasp.sweeps.launcher_bounds import check_launcher

    with pytest.raises(ConfigError) as ei:
        check_launcher(_launcher(target, **{key: value}))
    assert ei.value.key == f"hydra.launcher.{key}"
    assert "\n" not in str(ei.value)


def test_a_slurm_sweep_without_srun_is_refused_in_one_line_before_it_starts(monkeypatch, tmp_path):
    import shutil

    from softgrasp.__main__ import main
    from softgrasp.sweeps.launcher_bounds import check_cluster

    monkeypatch.setattr(shutil, "which", lambda name: None)  # not a SLURM node (CI's machine is not one either)
    with pytest.raises(ConfigError) as ei:
        check_cluster(_launcher("slurm"))
    assert ei.value.key == "hydra/launcher" and "srun" in str(ei.value) and "slurm_local" in str(ei.value)
    check_cluster(_launcher("local"))  # local processes need no cluster
    check_cluster(_launcher("joblib"))
    check_cluster(None)
    monkeypatch.setattr(shutil, "which", lambda name: "/usr/bin/srun")
    check_cluster(_launcher("slurm"))  # a login node: submitit finds its srun
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as ex:  # the command line's one-line refusal, exit 2
        main(["run", "--multirun", "hydra/launcher=slurm", "seed=0,1", "execute=dryrun"])
    assert ex.value.code == 2
    assert not (tmp_path / "outputs").exists()  # refused before Hydra made a sweep folder


@pytest.mark.parametrize("target,keys", [
    ("joblib", {}), ("joblib", {"n_jobs": 2}), ("joblib", {"n_jobs": -1}), ("joblib", {"n_jobs": None}),
    ("joblib", {"batch_size": "auto"}), ("joblib", {"batch_size": 4}), ("joblib", {"verbose": -1}),
    ("joblib", {"timeout": 3600.0}), ("local", {}), ("local", {"mem_gb": None, "cpus_per_task": None}),
    ("slurm", {}), ("slurm", {"timeout_min": 1_000_000_000}),
])
def test_launcher_keys_in_bounds_pass(target, keys):
    from softgrasp.sweeps.launcher_bounds import check_launcher

    check_launcher(_launcher(target, **keys))
    check_launcher(None)  # the basic launcher has no keys


@pytest.mark.parametrize("argv,says", [
    (["hydra/launcher=cores", "hydra.launcher.n_jobs=0", "seed=0,1"], "config key 'hydra.launcher.n_jobs'"),
    (["hydra/launcher=cores", "hydra.launcher.n_jobs=nan", "seed=0,1"], "hydra.launcher.n_jobs=nan"),
    (["hydra/launcher=slurm_local", "hydra.launcher.tasks_per_node=0", "seed=0,1"],
     "config key 'hydra.launcher.tasks_per_node'"),
    (["hydra/launcher=cores", "hydra.launcher.n_jobs=1,2", "seed=0,1"], "Hydra's own keys cannot be swept"),
])
def test_multirun_precheck_refuses_launcher_keys_in_one_line(argv, says, capsys):
    """The CLI's precheck composes Hydra's own overrides too: a bad launcher key is one line, exit 2,
    before any job (a sweep ended in joblib's or submitit's traceback with no table)."""
    from softgrasp.__main__ import _precheck
    from softgrasp.config import register_configs

    register_configs()
    with pytest.raises(SystemExit) as ei:
        _precheck(["--multirun", "n=4", *argv])
    assert ei.value.code == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("softgrasp: error:") and says in lines[0], lines


def test_multirun_precheck_passes_good_launcher_keys(capsys):
    from softgrasp.__main__ import _precheck
    from softgrasp.config import register_configs

    register_configs()
    _precheck(["--multirun", "n=4", "hydra/launcher=cores", "hydra.launcher.n_jobs=2", "hydra.sweep.dir=/tmp/x",
               "seed=0,1"])
    _precheck(["n=4", "hydra.run.dir=/tmp/x"])  # a single run's Hydra overrides compose as before
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_fuzz_sweeps_script_on_a_few_keys(tmp_path):
    """scripts/fuzz_sweeps.py (every numeric key at absurd values inside real CLI sweeps; see its
    docstring) on two keys and one launcher case (the whole pass: ~45 min here): no traceback, no job over 60 s, a complete
    result.json in every job folder, the default job ok after the bad ones, a row a job in the
    summary with its status, and refusals in one line with exit 2."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("fuzz_sweeps", Path(__file__).parents[1] / "scripts" / "fuzz_sweeps.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "s.jsonl"
    # two sweeps under the basic launcher (the cores launcher's loky start alone is ~10 s: its sweeps are
    # tests/test_sweeps.py's and test_kills.py's); nan is refused before the sweep (int keys)
    assert mod.main(["--keys", "seed,grasp.grid", "--values=-1,nan", "--cores-every", "0",
                     "--cases", "cores hydra.launcher.n_jobs=0", "--out", str(out)]) == 0
    answers = [json.loads(ln) for ln in out.read_text().splitlines()]
    COUNTS["fuzz_sweeps sample"] = len(answers)
    keyed = {(a["key"], a["value"], a.get("launcher")): a["verdict"] for a in answers if "key" in a}
    assert keyed == {("seed", "nan", None): "refused", ("seed", "-1", "basic"): "refused",
                     ("seed", "default", "basic"): "ok", ("grasp.grid", "nan", None): "refused",
                     ("grasp.grid", "-1", "basic"): "refused", ("grasp.grid", "default", "basic"): "ok"}, keyed
    case = [a for a in answers if "case" in a]
    assert [c["verdict"] for c in case] == ["refused"], case
