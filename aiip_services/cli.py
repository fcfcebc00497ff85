"""`comets aiip ...`: the image-processing core on files.

Registered through the ``comets.commands`` entry point.
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path
from typing import Annotated

import cv2
import typer

from aiip_services.core.homography import estimate
from bbcs.board import Blackboard
from bbcs.cli import options
from bbcs.errors import BlackboardError

app = typer.Typer(help="Application-independent image processing on files.", no_args_is_help=True)


def _grey(path: Path):
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        typer.secho(f"error: cannot read the image {path}", err=True, fg=typer.colors.RED)
        raise typer.Exit(2)
    return image


@app.command()
def homography(
    image_a: Annotated[Path, typer.Argument(help="First image (A).", exists=True, dir_okay=False)],
    image_b: Annotated[Path, typer.Argument(help="Second image (B).", exists=True, dir_okay=False)],
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Estimate H_b_from_a, the homography mapping pixel (x, y, 1) of A onto B."""
    a, b = _grey(image_a), _grey(image_b)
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
    """(name, BGR image) of a folder's images sorted by name, or of a video's frames."""
    if source.is_dir():
        for path in sorted(p for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
            yield path.name, cv2.imread(str(path), cv2.IMREAD_COLOR)
        return
    capture = cv2.VideoCapture(str(source))
    if not capture.isOpened():
        typer.secho(f"error: cannot open the video {source}", err=True, fg=typer.colors.RED)
        raise typer.Exit(2)
    index = 0
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        yield f"{source.stem}_{index:06d}.png", frame
        index += 1
    capture.release()


def _count(source: Path) -> int:
    if source.is_dir():
        return sum(1 for p in source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    capture = cv2.VideoCapture(str(source))
    n = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    capture.release()
    return max(n, 0)


@app.command()
def stabilise(
    source: Annotated[Path, typer.Argument(help="A folder of frames (sorted by name) or a video file.",
                                           exists=True)],
    out: Annotated[Path, typer.Option("--out", help="Folder for the stabilised frames and homographies.json.")],
) -> None:
    """Refer every frame to the first one; write the warped frames and homographies.json."""
    from aiip_services.core.stabilisation import Stabiliser

    out.mkdir(parents=True, exist_ok=True)
    stabiliser = Stabiliser()
    records, names, first_size = [], {}, None
    with typer.progressbar(_frames(source), length=_count(source) or None, label="stabilising",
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


@app.command("stabilise-service")
def stabilise_service(
    uav: Annotated[str, typer.Option(help="UAV whose cameras to stabilise ('*': all).")] = "*",
    camera: Annotated[str, typer.Option(help="Camera to stabilise ('*': all).")] = "*",
    scale: Annotated[float, typer.Option(help="Downscaling of the published stabilised frames.", min=0.05,
                                         max=1.0)] = 0.5,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Stabilise every camera stream on the blackboard: publish aiip/<uav>/<cam>/motion and .../stabilised."""
    from aiip_services.stabilise_service import StabiliseService

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        with Blackboard(settings, component="stabiliser") as board:
            service = StabiliseService(board, uav=uav, camera=camera, scale=scale)
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: service.stop())
            typer.echo(f"stabilising {service.selector} (Ctrl-C to stop)", err=True)
            service.run()
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None


def up_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """The AIIP services ``comets up`` starts: the stabiliser for every camera."""
    return [("aiip", "stabiliser", ["aiip", "stabilise-service"])]


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="aiip")
