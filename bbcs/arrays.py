"""Array field types for the message models.

Two families, chosen by size so payloads stay readable by plain msgpack:

- fixed small matrices (``Matrix3``, ``Covariance(n)``): tuples of rows of
  finite floats of an exact shape (validated natively by pydantic-core, which
  keeps the telemetry hot path cheap), serialised as nested lists of floats;
  :func:`as_matrix` gives the ndarray;
- variable arrays (``Points2``, ``Points3``, ``Covariances2``): float64 arrays
  of shape (N, k); ``model_dump()`` keeps them as arrays, which the codec
  writes as its ndarray msgpack extension (raw little-endian bytes), and JSON
  output writes as nested lists.

Every array must be finite; NaN or inf is rejected with the field's name.
"""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, BeforeValidator, Field, PlainSerializer, WithJsonSchema

_Finite = Annotated[float, Field(allow_inf_nan=False)]
NDARRAY_MARK = "x-ndarray"
"""The JSON-schema keyword that marks a variable array (its dtype and shape): in JSON a nested list, in a
payload the codec's ndarray extension (:func:`bbcs.codec.payload_schema` says so)."""


def _as_finite(value: Any, dtype: type) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"not a numeric array: {exc}") from None
    if not np.isfinite(array).all():
        raise ValueError("contains NaN or infinite values")
    return array


def _check_covariance(matrix: tuple[tuple[float, ...], ...]) -> tuple[tuple[float, ...], ...]:
    if min([row[i] for i, row in enumerate(matrix)]) < 0:
        raise ValueError("covariance must have a non-negative diagonal")
    if tuple(zip(*matrix)) != matrix:  # exact symmetry is the fast path
        for i, row in enumerate(matrix):
            for j in range(i):
                if abs(row[j] - matrix[j][i]) > 1e-9 * max(1.0, abs(row[j])):
                    raise ValueError(f"covariance must be symmetric: [{i}][{j}] != [{j}][{i}]")
    return matrix


def _fixed_type(rows: int, cols: int, *after: AfterValidator) -> Any:
    row = tuple[(_Finite,) * cols]
    matrix = tuple[(row,) * rows]  # pydantic-core also takes ndarrays for it
    return Annotated[matrix, *after] if after else matrix


def _points(k: int, dtype: type = np.float64):
    def validate(value: Any) -> np.ndarray:
        array = _as_finite(value, dtype)
        if array.size == 0:
            array = array.reshape(0, k)
        if array.ndim != 2 or array.shape[1] != k:
            raise ValueError(f"must have shape (N, {k}), got {array.shape}")
        return array
    return validate


def _nested_list(array: np.ndarray) -> list:
    return array.tolist()


def _points_type(k: int, dtype: type = np.float64) -> Any:
    return Annotated[
        np.ndarray,
        BeforeValidator(_points(k, dtype)),
        PlainSerializer(_nested_list, when_used="json"),
        WithJsonSchema({"type": "array", "description": f"array of shape (N, {k})", NDARRAY_MARK: f"{dtype().dtype.str} (N, {k})"}),
    ]


Matrix3 = _fixed_type(3, 3)
"""3×3 matrix as a tuple of rows, e.g. a homography or a camera matrix."""


def Covariance(n: int) -> Any:  # noqa: N802 - a type factory reads like a type
    """n×n symmetric covariance with a non-negative diagonal, a tuple of rows."""
    return _fixed_type(n, n, AfterValidator(_check_covariance))


def as_matrix(rows: tuple[tuple[float, ...], ...]) -> np.ndarray:
    """A fixed-size matrix field as a float64 ndarray."""
    return np.asarray(rows, dtype=np.float64)


Points2 = _points_type(2)
"""float64 array of shape (N, 2): pixel (x, y) or ground (east, north)."""

Points3 = _points_type(3)
"""float64 array of shape (N, 3): ENU points in metres."""

Covariances2 = Annotated[
    np.ndarray,
    BeforeValidator(lambda v: _check_cov_stack(_as_finite(v, np.float64))),
    PlainSerializer(_nested_list, when_used="json"),
    WithJsonSchema({"type": "array", "description": "array of shape (N, 2, 2)", NDARRAY_MARK: "<f8 (N, 2, 2)"}),
]
"""float64 array of shape (N, 2, 2): one 2×2 covariance per point."""


def _check_cov_stack(array: np.ndarray) -> np.ndarray:
    if array.size == 0:
        array = array.reshape(0, 2, 2)
    if array.ndim != 3 or array.shape[1:] != (2, 2):
        raise ValueError(f"must have shape (N, 2, 2), got {array.shape}")
    return array


def _heights(value: Any) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"not a numeric array: {exc}") from None
    if array.ndim != 2:
        raise ValueError(f"must have shape (H, W), got {array.shape}")
    if np.isinf(array).any():
        raise ValueError("contains infinite values (NaN marks a cell without data)")
    if array.size > MAX_GRID_CELLS:
        raise ValueError(f"{array.shape[1]} x {array.shape[0]} cells is over the {MAX_GRID_CELLS} a grid may have")
    return array


MAX_GRID_CELLS = 4_000_000
"""A grid field's largest size: 2000 × 2000 heights (16 MB as float32, the payload limit)."""

HeightGrid = Annotated[
    np.ndarray,
    BeforeValidator(_heights),
    PlainSerializer(_nested_list, when_used="json"),
    WithJsonSchema({"type": "array", "description": "float32 array of shape (H, W), NaN where there is no data",
                    NDARRAY_MARK: "<f4 (H, W)"}),
]
"""float32 array of shape (H, W): heights on a grid, NaN where there is no data."""


def no_points(*row_shape: int) -> np.ndarray:
    """An empty float64 array of shape (0, *row_shape), the default of point fields."""
    return np.zeros((0, *row_shape))
