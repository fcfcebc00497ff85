"""`comets aiip ...`: the image-processing core on files.

Registered through the ``comets.commands`` entry point.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from enum import Enum
from typing import Annotated, Optional

import cv2
import numpy as np
import typer

from aiip_core.homography import estimate, warm_up
from bbcs import keys
from bbcs.cli import options
from bbcs.cli.roles import run_until_stopped
from bbcs.files import FileRefused, output_file, output_folder
from bbcs.images import ImageRefused, check_file
from bbcs.settings import load_settings

app = typer.Typer(help="Application-independent image processing on files.", no_args_is_help=True)


def read_image(path: Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray | None:
    """An image file decoded by OpenCV once its header is within ``max_image_pixels`` (ImageRefused if
    not); None when OpenCV cannot decode it."""
    check_file(path, max_pixels=load_settings().max_image_pixels)
    image = cv2.imread(str(path), flags)
    return image if image is not None and image.size else None


def _image_or_exit(path: Path, flags: int, what: str = "the image") -> np.ndarray:
    try:
        image = read_image(path, flags)
    except ImageRefused as exc:
        raise options.fail(str(exc), 2) from None
    if image is None:
        raise options.fail(f"cannot read {what} {path}", 2)
    return image


def _output(make, path: Path) -> Path:
    try:
        return make(path)
    except FileRefused as exc:
        raise options.fail(f"--out {exc}", 2) from None


def _grey(path: Path):
    return _image_or_exit(path, cv2.IMREAD_GRAYSCALE)


@app.command("warm-up")
def warm_up_kernels() -> None:
    """Compile the image kernels (numba) into their on-disk cache: once per install (`make run` does it after
    installing, `comets up` before it starts the image services), so that no service's first frames wait
    for a compiler."""
    from aiip_core.tracker import warm_up as warm_up_tracker

    started = time.monotonic()
    warm_up()
    warm_up_tracker()
    typer.echo(f"image kernels ready ({time.monotonic() - started:.1f} s)", err=True)


def prepare(choices: dict) -> list[tuple[str, list[str]]]:
    """What ``comets up`` runs before starting the roles (the ``comets.prepare`` entry point): the kernels'
    compilation, which on a first start takes longer than a role's readiness wait."""
    return [("compiling the image kernels (numba: seconds once cached, up to a minute on a first start)",
             ["aiip", "warm-up"])]


@app.command()
def homography(
    image_a: Annotated[Path, typer.Argument(help="First image (A).", exists=True, dir_okay=False)],
    image_b: Annotated[Path, typer.Argument(help="Second image (B).", exists=True, dir_okay=False)],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Estimate H_b_from_a, the homography mapping pixel (x, y, 1) of A onto B."""
    a, b = _grey(image_a), _grey(image_b)
    warm_up()                              # the compiled kernels loaded first: "ms" is the estimation's own
    start = time.perf_counter()
    fit = estimate(a, b)
    ms = (time.perf_counter() - start) * 1e3
    if not fit:
        typer.secho(f"error: no homography between {image_a} and {image_b}: {fit.reason}", err=True,
                    fg=typer.colors.RED)
        raise typer.Exit(1)
    result = {"H_b_from_a": fit.H.tolist(), "inliers": fit.n_inliers, "matches": len(fit.matches),
              "residual_px": round(fit.residual_px, 4), "ms": round(ms, 2)}
    if as_json:
        typer.echo(json.dumps(result))
    else:
        typer.echo("\n".join(" ".join(f"{v:14.8g}" for v in row) for row in fit.H))
        typer.echo(f"{fit.n_inliers} inliers of {len(fit.matches)} matches, residual {fit.residual_px:.3f} px, "
                   f"{ms:.1f} ms", err=True)


VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def _frames(source: Path):
    """(name, BGR image or None if unreadable or too large) of a folder's images sorted by name, or of a
    video's frames."""
    if source.is_dir():
        for path in sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            try:
                yield path.name, read_image(path, cv2.IMREAD_COLOR)
            except ImageRefused:
                yield path.name, None
        return
    capture = cv2.VideoCapture(str(source))
    index = 0
    while capture.isOpened():
        ok, frame = capture.read()
        if not ok:
            break
        yield f"{source.stem}_{index:06d}.png", frame
        index += 1
    capture.release()


def _count(source: Path) -> int:
    """How many frames ``source`` has; exits with a clear error when it has none to read."""
    if source.is_dir():
        n = sum(1 for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not n:
            raise options.fail(f"{source}: no images ({', '.join(IMAGE_SUFFIXES)}) in the folder", 2)
        return n
    capture = cv2.VideoCapture(str(source))
    try:
        if not capture.isOpened() or not capture.grab():
            raise options.fail(f"{source}: not a video this program can read", 2)
        width, height = capture.get(cv2.CAP_PROP_FRAME_WIDTH), capture.get(cv2.CAP_PROP_FRAME_HEIGHT)
        if width * height > load_settings().max_image_pixels:
            raise options.fail(f"{source}: frames of {width:.0f} x {height:.0f} pixels are over the limit "
                               "(max_image_pixels)", 2)
        return max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
    finally:
        capture.release()


@app.command()
def stabilise(
    source: Annotated[Path, typer.Argument(help="A folder of frames (sorted by name) or a video file.",
                                           exists=True)],
    out: Annotated[Path, typer.Option("--out", help="Folder for the stabilised frames and homographies.json.")],
) -> None:
    """Refer every frame to the first one; write the warped frames and homographies.json."""
    from aiip_core.stabilisation import Stabiliser

    total = _count(source)
    out = _output(output_folder, out)
    stabiliser = Stabiliser()
    records, names, first_size = [], {}, None
    with typer.progressbar(_frames(source), length=total or None, label="stabilising",
                           file=None) as frames:
        for name, image in frames:
            if image is None:
                records.append({"file": name, "status": "unreadable image", "ref": None, "H_first_from_cur": None,
                                "H_ref_from_cur": None, "inliers": 0})
                continue
            first_size = first_size or (image.shape[1], image.shape[0])
            step = stabiliser.step(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
            names[step.index] = name
            ok = step.status == "ok"
            if ok:
                cv2.imwrite(str(out / name), cv2.warpPerspective(image, step.H_first_from_cur, first_size))
            records.append({"file": name, "status": step.status, "ref": names.get(step.ref_index),
                            "H_first_from_cur": step.H_first_from_cur.tolist() if ok else None,
                            "H_ref_from_cur": step.H_ref_from_cur.tolist() if ok else None,
                            "inliers": step.inliers})
    (out / "homographies.json").write_text(json.dumps(records, indent=1))
    failed = sum(r["status"] != "ok" for r in records)
    typer.echo(f"{len(records) - failed} of {len(records)} frames stabilised into {out}"
               + (f"; {failed} failed (see homographies.json)" if failed else ""), err=True)
    if failed == len(records):
        raise options.fail(f"no frame of {source} could be stabilised")


@app.command()
def track(
    source: Annotated[Path, typer.Argument(help="A folder of frames (sorted by name) or a video file.",
                                           exists=True)],
    template: Annotated[Path, typer.Option(help="The object to follow: a grey or colour patch.", exists=True,
                                           dir_okay=False)],
    out: Annotated[Path, typer.Option("--out", help="Folder for detections.json and the annotated frames.")],
    frame_hz: Annotated[float, typer.Option(help="Frame rate of the source (for the tracker's timing).",
                                            min=0.01)] = 5.0,
) -> None:
    """Follow a template through frames: write detections.json (one object a frame) and annotated frames."""
    from aiip_core.stabilisation import Stabiliser
    from aiip_core.tracker import Tracker

    patch = _image_or_exit(template, cv2.IMREAD_GRAYSCALE, "the template")
    try:
        tracker = Tracker(patch)
    except ValueError as exc:
        raise options.fail(f"{template}: {exc}") from None
    total = _count(source)
    out = _output(output_folder, out)
    stabiliser, previous, records = Stabiliser(), None, []
    colours = {"found": (0, 255, 0), "coasting": (0, 200, 255)}
    with typer.progressbar(_frames(source), length=total or None, label="tracking", file=None) as frames:
        for index, (name, image) in enumerate(frames):
            if image is None:
                records.append({"file": name, "state": "unreadable image", "centre_px": None, "box_px": None,
                                "score": 0.0})
                previous = None
                continue
            gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
            step = stabiliser.step(gray)
            motion = np.linalg.inv(step.H_prev_from_cur) if step.H_prev_from_cur is not None else None
            fix = tracker.step(previous, gray, motion, int(index * 1e9 / frame_hz), step.outliers_px)
            previous = gray
            records.append({"file": name, "state": fix.state, "centre_px": fix.centre, "box_px": fix.box,
                            "score": round(fix.score, 2)})
            if fix.box is not None:
                x, y, w, h = (int(round(v)) for v in fix.box)
                cv2.rectangle(image, (x, y), (x + w, y + h), colours[fix.state], 2)
            cv2.putText(image, f"{fix.state} {fix.score:.1f}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                        (255, 255, 255), 2)
            cv2.imwrite(str(out / (Path(name).stem + ".png")), image)
    (out / "detections.json").write_text(json.dumps(records, indent=1))
    found = sum(r["state"] == "found" for r in records)
    typer.echo(f"found in {found} of {len(records)} frames; detections.json and annotated frames in {out}", err=True)


class FireChannel(str, Enum):
    ir = "ir"
    visual = "visual"


class TemperatureUnit(str, Enum):
    C = "C"
    K = "K"
    counts = "counts"


FlameModelOpt = Annotated[Optional[Path], typer.Option(
    "--flame-model", help="A flame classifier trained by `comets aiip train-flames` for visual images "
                          "(default: the colour rule).", exists=True, dir_okay=False)]


def _flame_model(path: Path | None):
    from aiip_core.flame_classifier import FlameModel

    if path is None:
        return None
    try:
        return FlameModel.load(path)
    except ValueError as exc:
        raise options.fail(str(exc), 2) from None


PLAUSIBLE_C = (-100.0, 2000.0)
"""Scene temperatures (°C) a radiometric image can hold: a polar sky to the hottest flames."""


def _unit_of(path: Path, pixels: np.ndarray, given: TemperatureUnit | None) -> tuple[str, str]:
    """(the unit of a one-channel infrared image, how it was known): as given, counts for integers,
    inferred from the range for floats (°C or K, whichever makes it a plausible scene), else refused."""
    if given is not None:
        return given.value, "given"
    if not np.issubdtype(pixels.dtype, np.floating):
        return TemperatureUnit.counts.value, "integer counts"
    finite = pixels[np.isfinite(pixels)]
    if finite.size == 0:
        raise options.fail(f"{path} has no finite temperature", 2)
    lo, hi = float(finite.min()), float(finite.max())
    fits = [unit for unit, offset in (("C", 0.0), ("K", 273.15))
            if PLAUSIBLE_C[0] <= lo - offset and hi - offset <= PLAUSIBLE_C[1]]
    if fits:                                       # both fit: kelvin (a scene all above 173 °C is all fire)
        return fits[-1], f"inferred from the range {lo:.4g} to {hi:.4g}"
    raise options.fail(f"{path} holds values from {lo:.4g} to {hi:.4g}: neither a scene in °C nor in K; "
                       "give --unit C, K or counts", 2)


@app.command("fire-mask")
def fire_mask(
    image: Annotated[Path, typer.Argument(help="A radiometric TIFF, a thermal image or a visual image.",
                                          exists=True, dir_okay=False)],
    out: Annotated[Path, typer.Option("--out", help="The mask to write (PNG, 255 = fire, the image's size).")],
    channel: Annotated[Optional[FireChannel], typer.Option(
        help="ir: temperatures or a thermal palette (a colour thermal image is taken as its grey levels); "
             "visual: flame colour. Default: ir for one-channel images (radiometric TIFF), visual for colour "
             "ones.")] = None,
    unit: Annotated[Optional[TemperatureUnit], typer.Option(
        help="The infrared image's unit: C or K (fire is at least 100 °C), counts (no temperature: the "
             "image's own histogram). Default: counts for integer images, C or K from a float image's "
             "range.")] = None,
    flame_model: FlameModelOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the threshold used and the fire area as JSON.")] = False,
) -> None:
    """Segment the fire of one image into a mask."""
    from aiip_core.fire_segmentation import Unit, infrared_mask, visual_mask

    out = _output(output_file, out)
    pixels = _image_or_exit(image, cv2.IMREAD_UNCHANGED)
    colour = pixels.ndim == 3 and pixels.shape[2] >= 3
    channel = channel or (FireChannel.visual if colour else FireChannel.ir)
    if channel is FireChannel.visual:
        if not colour:
            raise options.fail(f"{image} has one channel; visual segmentation needs a colour image "
                               "(use --channel ir)", 2)
        bgr = pixels[..., :3]
        if bgr.dtype == np.uint16:
            bgr = (bgr >> 8).astype(np.uint8)                       # 16-bit colour: its high byte
        elif bgr.dtype != np.uint8:
            raise options.fail(f"{image}: a visual image of {bgr.dtype} pixels; give 8 or 16-bit colour", 2)
        bgr = np.ascontiguousarray(bgr)
        flames = _flame_model(flame_model)
        mask = flames.mask(bgr) if flames is not None else visual_mask(bgr)
        report = {"method": "flame model" if flames is not None else "colour rule"}
    else:
        grey = cv2.cvtColor(pixels[..., :3], cv2.COLOR_BGR2GRAY) if colour else pixels
        name, known = _unit_of(image, grey, unit)
        mask, threshold = infrared_mask(grey, unit=None if name == "counts" else Unit(name))
        report = {"unit": name, "unit_known": known, "threshold": threshold.value,
                  "threshold_c": threshold.celsius, "contrast": round(threshold.contrast, 2),
                  "fire": threshold.fire, "reason": threshold.reason or None}
    if not cv2.imwrite(str(out), mask.astype(np.uint8) * 255):
        raise options.fail(f"cannot write {out}", 2)
    report = {"image": str(image), "channel": channel.value, **report, "fire_area_px": int(mask.sum()),
              "mask": str(out)}
    if as_json:
        typer.echo(json.dumps(report))
    else:
        why = f"; no fire: {report['reason']}" if report.get("reason") else ""
        typer.echo(f"{image}: {report['fire_area_px']} fire pixels ({channel.value}"
                   + (f", threshold {report['threshold']:.4g} {report['unit']}" if "threshold" in report else "")
                   + f"{why}) -> {out}")


@app.command("train-flames")
def train_flames(
    data: Annotated[Path, typer.Option("--data", help="A folder of images/ and masks/<stem>_mask.png (255 = fire), "
                                       "as ../shared/data/fire_rgb_yang2021.", exists=True, file_okay=False)],
    out: Annotated[Path, typer.Option("--out", help="The model file to write (.npz).")],
    loio: Annotated[bool, typer.Option("--loio", help="Also judge it: leave each image out, train on the rest, "
                                       "report its IoU against the colour rules.")] = False,
    fire_free: Annotated[Optional[Path], typer.Option(
        "--fire-free", help="A folder of photos without fire (red and orange things that are not flames) to "
        "train on as well.", exists=True, file_okay=False)] = None,
) -> None:
    """Train the flame classifier for visual images from photos with fire masks."""
    from aiip_core.fire_segmentation import visual_mask
    from aiip_services.flame_training import chen_mask, iou, leave_one_image_out, read_fire_free, read_samples, train

    out = _output(output_file, out)
    try:
        max_pixels = load_settings().max_image_pixels
        samples = read_samples(data, max_pixels)
        negatives = read_fire_free(fire_free, max_pixels=max_pixels) if fire_free is not None else []
    except ValueError as exc:
        raise options.fail(str(exc), 2) from None
    if loio:
        rows = []
        for name, model in leave_one_image_out(samples, progress=lambda text: typer.echo(text, err=True),
                                               fire_free=negatives):
            sample = next(s for s in samples if s.name == name)
            rows.append((iou(model.mask(sample.bgr), sample.fire), iou(visual_mask(sample.bgr), sample.fire),
                         iou(chen_mask(sample.bgr), sample.fire)))
            typer.echo(f"{name}: IoU model {rows[-1][0]:.3f}, colour rule {rows[-1][1]:.3f}, Chen {rows[-1][2]:.3f}")
        mean = np.mean(rows, axis=0)
        typer.echo(f"left one image out, mean IoU: model {mean[0]:.3f}, colour rule {mean[1]:.3f}, Chen {mean[2]:.3f}")
    typer.echo(f"training on {len(samples)} images and {len(negatives)} without fire", err=True)
    try:
        train(samples + negatives).save(out)
    except ValueError as exc:
        raise options.fail(str(exc), 2) from None
    typer.echo(f"flame model of {len(samples)} images" + (f" and {len(negatives)} without fire" if negatives else "")
               + f" -> {out}")


def _vector(text: str, n: int, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != n or not all(map(math.isfinite, values)):
        raise typer.BadParameter(f"{what} must be {n} comma-separated numbers, e.g. {','.join(['0'] * n)}")
    return values


@app.command()
def geolocate(
    pixel: Annotated[str, typer.Option(help="The pixel X,Y to locate.")],
    camera_file: Annotated[Path | None, typer.Option("--camera", help="CameraInfo as JSON (as `comets bb get "
                                                     "--json` prints it).", exists=True, dir_okay=False)] = None,
    pose_file: Annotated[Path | None, typer.Option("--pose", help="Telemetry as JSON: the UAV's pose and its "
                                                   "covariance.", exists=True, dir_okay=False)] = None,
    image: Annotated[Path | None, typer.Option(help="A real image with EXIF GPS and DJI gimbal attitude (instead "
                                               "of --camera and --pose).", exists=True, dir_okay=False)] = None,
    ground_alt: Annotated[float | None, typer.Option(help="With --image: the ground's altitude, m (default: from "
                                                     "the image's relative altitude).")] = None,
    dem: Annotated[Path | None, typer.Option(help="The terrain: a GeoTIFF elevation model or a LAS/LAZ point cloud "
                                             "(default: the plane of the ground).", exists=True, dir_okay=False)] = None,
    vertical_offset: Annotated[float, typer.Option(help="With --dem: the geoid's height above the ellipsoid there, "
                                                   "m, added to the file's heights (0: they are ellipsoidal).")] = 0.0,
    sigma_m_deg: Annotated[str, typer.Option(help="With --image: 1-sigma position (m) and attitude (deg) "
                                             "errors.")] = "3,2",
    pixel_sigma: Annotated[float, typer.Option(help="1-sigma pixel error.", min=0.0)] = 1.0,
    max_range: Annotated[float, typer.Option(help="Farthest ground point, m from the camera.", min=1.0)] = 5000.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Locate a pixel on the ground (the plane, or a terrain model) from a camera and pose: lat, lon, ENU and
    the 1-sigma ellipse."""
    from aiip_services import locating
    from geometry.errors import ElevationFileError

    x, y = _vector(pixel, 2, "--pixel")
    try:
        if image is not None:
            sigma_pos, sigma_att = _vector(sigma_m_deg, 2, "--sigma-m-deg")
            view = locating.from_photo(image, ground_alt, sigma_pos, sigma_att)
        elif camera_file is not None and pose_file is not None:
            view = locating.from_messages(camera_file, pose_file)
        else:
            raise typer.BadParameter("give --camera and --pose, or --image")
        ground = locating.ground_of(view, dem, vertical_offset, max_range)
        result = locating.locate_pixel(view, (x, y), ground, pixel_sigma, max_range)
    except (ElevationFileError, FileRefused, ValueError) as exc:
        raise options.fail(str(exc)) from None
    if as_json:
        typer.echo(json.dumps(result))
    else:
        e, n, u = result["enu_m"]
        shape = result["ellipse_m"]
        typer.echo(f"lat {result['lat_deg']:.7f}  lon {result['lon_deg']:.7f}  alt {result['alt_m']:.1f} m")
        typer.echo(f"ENU east {e:.2f} m  north {n:.2f} m  up {u:.2f} m")
        typer.echo(f"1-sigma ellipse {shape['semi_major']:.2f} m x {shape['semi_minor']:.2f} m, major axis "
                   f"{shape['azimuth_deg']:.0f} deg east of north")


services_app = typer.Typer(help="The image services installed (entry-point group comets.services).",
                           no_args_is_help=True)


@services_app.command("list")
def services_list() -> None:
    """List every image service offered by the installed packages: its API version, what it reads and writes,
    the schemas it declares, where it comes from, and why it cannot be used if it cannot."""
    from bbcs.extensions import load_installed
    from service_layer.plugins import discover, listing

    schemas = {name for loaded in load_installed() for name in loaded.schemas}
    found = discover()
    if not found:
        raise options.fail("no services installed (entry-point group comets.services)")
    typer.echo("\n".join(listing(found, schemas)))


@services_app.command("workers")
def services_workers(
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """List the live instances of every image service and the UAVs each says it serves (its beat,
    service_layer.sharing); a token without beats is no instance at work, and said so."""
    from bbcs.board import Blackboard
    from bbcs.errors import BlackboardError
    from service_layer.sharing import instances

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        with Blackboard(settings, component="services") as board:
            services = instances(board)
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    if not services:
        raise options.fail(f"no instances of any image service in mission {settings.mission}")
    for (role, name), members in sorted(services.items()):
        working = {member: uavs for member, uavs in members.items() if uavs is not None}
        typer.echo(f"{role}/{name}: {len(working)} instance(s)")
        for member, uavs in sorted(members.items()):
            served = "(a token without beats: not at work, not counted)" if uavs is None else \
                ", ".join(uavs) or "(no UAV present)"
            typer.echo(f"  {member}  {served}")


SetOpt = Annotated[Optional[list[str]], typer.Option(
    "--set", help="A declared parameter, NAME.FIELD=VALUE (repeatable; `comets services params` lists them).")]


@services_app.command("params")
def services_params(
    names: Annotated[Optional[list[str]], typer.Argument(help="The services (default: every one installed).")] = None,
) -> None:
    """List the parameters each service (and consumer) declares: name, type, default, what it is."""
    from service_layer.plugins import CONSUMERS, discover, parameter_lines

    installed = discover() + discover(CONSUMERS, "consumer")
    found = [d for d in installed if d.plugin is not None and (not names or d.name in names)]
    missing = sorted(set(names or []) - {d.name for d in found})
    if missing:
        raise options.fail(f"no such service or consumer: {', '.join(missing)} (`comets services list`)", 2)
    typer.echo("\n".join(parameter_lines(found)))


@services_app.command("run")
def services_run(
    names: Annotated[list[str], typer.Argument(help="The services to run (comets services list), in one process.")],
    set_: SetOpt = None,
    uav: Annotated[str, typer.Option(help="The UAV whose streams they serve ('*': all, shared with the other "
                                          "instances).")] = "*",
    camera: Annotated[str, typer.Option(help="The camera whose streams they serve ('*': all).")] = "*",
    workers: Annotated[Optional[int], typer.Option(help="Executor workers (default: the host's core budget, "
                                                        "COMETS_CORES).", min=1, max=64)] = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Run installed image services in one process: one subscription per key and one decode per frame for all
    of them, their work on one pool of workers picked fairly across the streams; each isolated (one that
    fails is reported under errors/<component> and the others go on)."""
    from bbcs.extensions import load_installed
    from service_layer.host import Host
    from service_layer.plugins import discover, parameters_of

    load_installed()
    found = discover()
    try:
        params = parameters_of(set_ or [], found, names)
    except ValueError as exc:
        raise options.fail(str(exc), 2) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        streams = {k: keys.validate_segment(v, what=k) for k, v in (("uav", uav), ("camera", camera)) if v != "*"}
    except ValueError as exc:
        raise options.fail(str(exc).splitlines()[0], 2) from None
    component = names[0] if len(names) == 1 else "services"
    run_until_stopped(settings, component, lambda board: Host(board, found, names, params=params, workers=workers,
                                                              streams=streams),
                      f"services running {', '.join(names)} (Ctrl-C to stop)")


def up_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """The AIIP services ``comets up`` starts: the stabiliser, the geo-reference, the tracker (which waits for
    track commands) and the fire service for every camera, in one process (``choices["isolate"]``: one each),
    ``choices["workers"]`` instances of it (they share the UAVs, :mod:`service_layer.sharing`), each given the
    ``choices["set"]`` parameters of its services."""
    from service_layer.plugins import passed_on

    names = ["stabiliser", "georef", "tracker", "fire"]
    settings = choices.get("set", [])
    if choices.get("isolate"):
        hosts = [("aiip", name, ["services", "run", name, *passed_on(settings, [name])]) for name in names]
    else:
        hosts = [("aiip", "services", ["services", "run", *names, *passed_on(settings, names)])]
    return [host for host in hosts for _ in range(choices.get("workers", 1))]


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="aiip")
    root.add_typer(services_app, name="services")
