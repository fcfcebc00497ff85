"""`comets aiip ...`: the image-processing core on files.

Registered through the ``comets.commands`` entry point.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import cv2
import typer

from aiip_services.core.homography import estimate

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


def register(root: typer.Typer) -> None:
    root.add_typer(app, name="aiip")
