"""What a scanning fibre images (issue 18): targets in the scan plane, detector samples read
through the optical spot at the tip's true position, reconstruction onto a pixel grid from the
positions the scanner assumes, and the image-quality metrics (SSIM and PSNR from scikit-image,
the geometric distortion, the fill factor, the resolution on a bar chart).

Geometry: a target covers a square field of view of side ``field_of_view_m`` centred on the
scan's origin (x to the right, y up; row 0 of an image array is the top, y = +fov/2). SI inside.

Image formation: a detector sample is the target convolved with a Gaussian spot (FWHM
``spot_fwhm_m``: a fibre's mode field), read at the tip's true position (bilinear between the
target's pixels; 0 outside the field), plus white detector noise (std ``detector_noise`` of
the full scale 1). Reconstruction: each sample is binned into the pixel of its assumed position
(the mean of the samples that fall in it); pixels without a sample inside the pattern's field
(its mask) are holes, counted, then filled from the binned pixels around them (a normalised
convolution with a one-pixel Gaussian; the nearest binned pixel where none is near).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Optional, Tuple

import numpy as np
from scipy import ndimage

__all__ = ["TARGETS", "Reconstruction", "Target", "bar_chart", "distortion", "dot_grid",
           "fill_factor", "image_metrics", "load_target", "make_target", "reconstruct",
           "resolution", "sample_target", "siemens_star", "star_mtf"]

#: The generated targets of ``make_target`` (a file path is the other choice).
TARGETS = ("usaf", "star", "grid")
#: Pixels of a generated target (its raster, finer than any reconstruction).
TARGET_PIXELS = 512
#: A bar group counts as resolved when its bars' Michelson contrast reaches this (the
#: Rayleigh criterion's dip between two points is 26 %: 0.15 in Michelson contrast; we take a
#: stricter 0.2).
RESOLVED_CONTRAST = 0.2
#: A Siemens star's outer radius, of the field of view.
STAR_RADIUS = 0.48
#: Samples per ring of ``star_mtf`` (many per spoke pair at every radius it reads).
MTF_RING_SAMPLES = 2048


@dataclass
class Target:
    """A target: ``image`` (P, P) in [0, 1] (row 0 at y = +fov/2), its square field of view
    (m), a name, and for bar charts the elements (bar width m, (x0, x1, y0, y1) box m,
    orientation) the resolution is measured on."""

    image: np.ndarray
    field_of_view_m: float
    name: str
    elements: list = field(default_factory=list)
    #: A Siemens star's spoke count and outer radius (m); None for other targets.
    spokes: Optional[int] = None
    star_radius_m: Optional[float] = None

    @property
    def pixel_m(self) -> float:
        return self.field_of_view_m / self.image.shape[0]


def _check_fov(field_of_view_m: float) -> float:
    if not (np.isfinite(field_of_view_m) and field_of_view_m > 0):
        raise ValueError(f"field_of_view_m = {field_of_view_m} m is invalid: must be finite and "
                         "> 0")
    return float(field_of_view_m)


def _coordinates(pixels: int, field_of_view_m: float):
    """Pixel centres (x along columns, y along rows, row 0 at the top), m."""
    centres = (np.arange(pixels) + 0.5) / pixels * field_of_view_m - field_of_view_m / 2
    return np.meshgrid(centres, centres[::-1])


def bar_chart(field_of_view_m: float, pixels: int = TARGET_PIXELS) -> Target:
    """A bar-group resolution chart in the style of USAF 1951: elements of three bars (bar =
    gap = width w, length 5 w), a group of vertical and one of horizontal bars per element,
    the widths falling by 2^(1/3) per element from fov/20 over 9 elements (three octaves, to
    fov/160), laid out in rows from the top left. Bright bars on a dark ground."""
    fov = _check_fov(field_of_view_m)
    x, y = _coordinates(pixels, fov)
    image = np.zeros((pixels, pixels))
    elements = []
    widest, gap, edge = fov / 20.0, 0.025 * fov, 0.47 * fov
    cursor_x, cursor_y, row_height = -edge, edge, 0.0
    for index in range(9):
        width = widest * 2.0 ** (-index / 3.0)
        size = 5.0 * width
        if cursor_x + 2 * size + gap > edge:  # next row
            cursor_x, cursor_y, row_height = -edge, cursor_y - row_height - gap, 0.0
        if cursor_y - size < -edge:
            break
        for orientation, x0 in (("vertical bars", cursor_x), ("horizontal bars",
                                                              cursor_x + size + 0.3 * size)):
            box = (x0, x0 + size, cursor_y - size, cursor_y)
            inside = (x >= box[0]) & (x < box[1]) & (y >= box[2]) & (y < box[3])
            across = (x - box[0]) if orientation == "vertical bars" else (box[3] - y)
            image[inside & (np.floor(across / width) % 2 == 0)] = 1.0
            elements.append({"bar_width_m": width, "box_m": box, "orientation": orientation})
        cursor_x += 2.3 * size + gap
        row_height = max(row_height, size)
    return Target(image, fov, "usaf", elements)


def siemens_star(field_of_view_m: float, spokes: int = 16,
                 pixels: int = TARGET_PIXELS) -> Target:
    """A Siemens star of ``spokes`` bright spokes filling the field's inscribed disc. 16 by
    default: over a 16 µm field its rings span 0.35 cycles/µm (the rim) up to the pixels'
    Nyquist, so a 0.5 µm spot's MTF50 (0.88 cycles/µm) lies inside the range it reads."""
    fov = _check_fov(field_of_view_m)
    x, y = _coordinates(pixels, fov)
    theta = np.arctan2(y, x)
    if not (isinstance(spokes, (int, np.integer)) and 4 <= spokes <= 720):
        raise ValueError(f"spokes = {spokes!r} is invalid: must be an integer in 4..720")
    image = ((np.sin(spokes * theta) > 0) & (np.hypot(x, y) < STAR_RADIUS * fov)).astype(float)
    return Target(image, fov, "star", spokes=int(spokes), star_radius_m=STAR_RADIUS * fov)


def dot_grid(field_of_view_m: float, spacing_fraction: float = 0.1,
             pixels: int = TARGET_PIXELS) -> Target:
    """Bright dots (diameter spacing / 3) on a square grid of ``spacing_fraction`` of the field:
    the grid makes a distortion visible."""
    fov = _check_fov(field_of_view_m)
    x, y = _coordinates(pixels, fov)
    spacing = spacing_fraction * fov
    dx = (x + fov / 2) % spacing - spacing / 2
    dy = (y + fov / 2) % spacing - spacing / 2
    image = (np.hypot(dx, dy) < spacing / 6).astype(float)
    return Target(image, fov, "grid")


def load_target(path, field_of_view_m: float) -> Target:
    """A user's image (PNG, TIFF, ... read by scikit-image) as a target: grey levels scaled to
    [0, 1], cropped to its central square. ValueError naming the file when it cannot be read or
    is not an image."""
    from skimage import color, io

    fov = _check_fov(field_of_view_m)
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"target {path}: no such file")
    try:
        # From the bytes: the readers leave a file open when a file is not an image.
        image = np.asarray(io.imread(BytesIO(path.read_bytes())), dtype=float)
    except Exception as error:  # scikit-image raises many kinds for a file that is no image
        raise ValueError(f"target {path}: not an image ({type(error).__name__}: {error})"
                         ) from None
    if image.ndim == 3:
        if image.shape[2] == 4:
            image = image[..., :3]
        image = color.rgb2gray(image / (255.0 if image.max() > 1 else 1.0))
    if image.ndim != 2 or min(image.shape) < 8:
        raise ValueError(f"target {path}: an image of shape {image.shape} is not a picture of "
                         "at least 8 x 8 pixels")
    rows, columns = image.shape
    side = min(rows, columns)
    top, left = (rows - side) // 2, (columns - side) // 2
    image = image[top:top + side, left:left + side]
    low, high = float(image.min()), float(image.max())
    image = (image - low) / (high - low) if high > low else np.zeros_like(image)
    return Target(image, fov, path.name)


def make_target(name_or_path: str, field_of_view_m: float) -> Target:
    """``usaf``, ``star``, ``grid`` or the path of an image file."""
    makers = {"usaf": bar_chart, "star": siemens_star, "grid": dot_grid}
    if name_or_path in makers:
        return makers[name_or_path](field_of_view_m)
    return load_target(name_or_path, field_of_view_m)


def _blurred(target: Target, spot_fwhm_m: float) -> np.ndarray:
    if not (np.isfinite(spot_fwhm_m) and spot_fwhm_m >= 0):
        raise ValueError(f"spot_fwhm_m = {spot_fwhm_m} m is invalid: must be finite and >= 0")
    sigma = spot_fwhm_m / (2.0 * np.sqrt(2.0 * np.log(2.0))) / target.pixel_m
    return ndimage.gaussian_filter(target.image, sigma, mode="constant") if sigma > 0 else \
        target.image


def sample_target(target: Target, positions: np.ndarray, *, spot_fwhm_m: float = 0.5e-6,
                  detector_noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """The detector's samples (N,) with the tip at ``positions`` (N, 2) m (see the module)."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 2 or not np.all(np.isfinite(positions)):
        raise ValueError("positions must be finite, of shape (N, 2), m")
    if not (np.isfinite(detector_noise) and detector_noise >= 0):
        raise ValueError(f"detector_noise = {detector_noise} is invalid: must be finite and >= 0")
    blurred = _blurred(target, spot_fwhm_m)
    pixels = target.image.shape[0]
    fov = target.field_of_view_m
    columns = (positions[:, 0] + fov / 2) / fov * pixels - 0.5
    rows = (fov / 2 - positions[:, 1]) / fov * pixels - 0.5
    values = ndimage.map_coordinates(blurred, [rows, columns], order=1, mode="constant",
                                     cval=0.0)
    if detector_noise > 0:
        values = values + np.random.default_rng(seed).normal(0.0, detector_noise, len(values))
    return values


@dataclass
class Reconstruction:
    """An image on a (pixels, pixels) grid over the field of view: the binned means with the
    holes filled, the count of samples per pixel, the field's mask, and the hole count."""

    image: np.ndarray
    counts: np.ndarray
    mask: np.ndarray
    holes: int
    field_of_view_m: float

    @property
    def pixel_m(self) -> float:
        return self.field_of_view_m / self.image.shape[0]


def _pixel_index(positions: np.ndarray, pixels: int, fov: float):
    columns = np.floor((positions[:, 0] + fov / 2) / fov * pixels).astype(int)
    rows = np.floor((fov / 2 - positions[:, 1]) / fov * pixels).astype(int)
    inside = (columns >= 0) & (columns < pixels) & (rows >= 0) & (rows < pixels)
    return rows, columns, inside


def reconstruct(values: np.ndarray, positions: np.ndarray, *, pixels: int,
                field_of_view_m: float, mask: Optional[np.ndarray] = None) -> Reconstruction:
    """Bins the samples ``values`` (N,) at their assumed ``positions`` (N, 2) m into a
    (pixels, pixels) grid and fills the holes inside ``mask`` (default: every pixel)."""
    if not (isinstance(pixels, (int, np.integer)) and 8 <= pixels <= 4096):
        raise ValueError(f"pixels = {pixels!r} is invalid: must be an integer in 8..4096")
    fov = _check_fov(field_of_view_m)
    values = np.asarray(values, dtype=float)
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (len(values), 2):
        raise ValueError(f"positions have shape {positions.shape}: expected ({len(values)}, 2)")
    rows, columns, inside = _pixel_index(positions, pixels, fov)
    flat = rows[inside] * pixels + columns[inside]
    counts = np.bincount(flat, minlength=pixels * pixels).reshape(pixels, pixels)
    sums = np.bincount(flat, weights=values[inside], minlength=pixels * pixels).reshape(
        pixels, pixels)
    mask = np.ones((pixels, pixels), dtype=bool) if mask is None else np.asarray(mask, bool)
    filled = counts > 0
    image = np.where(filled, sums / np.maximum(counts, 1), 0.0)
    holes = mask & ~filled
    if holes.any() and filled.any():
        # Normalised convolution (Knutsson & Westin 1993): a Gaussian-weighted mean of the
        # binned pixels around each hole (sigma one pixel); where none is near, the nearest
        # binned pixel (an exact distance transform). Scattered-point triangulation would be
        # linear too but is slow and ill-conditioned on a regular pixel grid.
        weight = ndimage.gaussian_filter(filled.astype(float), 1.0, mode="constant")
        smooth = ndimage.gaussian_filter(image * filled, 1.0, mode="constant")
        near = weight > 1e-3
        estimate = np.where(near, smooth / np.maximum(weight, 1e-300), 0.0)
        _, (nearest_rows, nearest_columns) = ndimage.distance_transform_edt(
            ~filled, return_indices=True)
        estimate = np.where(near, estimate, image[nearest_rows, nearest_columns])
        image[holes] = estimate[holes]
    image[~mask] = 0.0
    return Reconstruction(image, counts, mask, int(holes.sum()), fov)


def fill_factor(reconstruction: Reconstruction) -> float:
    """Pixels of the field that hold at least one sample, over the field's pixels."""
    inside = reconstruction.mask
    return float(np.count_nonzero(reconstruction.counts[inside] > 0) / max(inside.sum(), 1))


def distortion(true_positions: np.ndarray, assumed_positions: np.ndarray,
               pixel_m: float) -> dict:
    """The geometric distortion: the field of true minus assumed positions per sample, its
    RMS and max length (µm and pixels) and its mean vector (a constant offset shows there)."""
    error = np.asarray(true_positions, float) - np.asarray(assumed_positions, float)
    length = np.linalg.norm(error, axis=1)
    rms = float(np.sqrt(np.mean(length ** 2)))
    largest = float(np.max(length))
    mean = error.mean(axis=0)
    return {"distortion_rms_um": rms * 1e6, "distortion_max_um": largest * 1e6,
            "distortion_rms_px": rms / pixel_m, "distortion_max_px": largest / pixel_m,
            "distortion_mean_um": [float(mean[0]) * 1e6, float(mean[1]) * 1e6]}


def _box_pixels(box, pixels: int, fov: float) -> Tuple[slice, slice]:
    x0, x1, y0, y1 = box
    c0 = int(np.ceil((x0 + fov / 2) / fov * pixels))
    c1 = int(np.floor((x1 + fov / 2) / fov * pixels))
    r0 = int(np.ceil((fov / 2 - y1) / fov * pixels))
    r1 = int(np.floor((fov / 2 - y0) / fov * pixels))
    return slice(r0, r1), slice(c0, c1)


def resolution(image: np.ndarray, target: Target, field_of_view_m: float) -> dict:
    """The finest bar element of a bar chart whose bars are resolved in ``image``: the mean
    profile across an element's bars (averaged along them) has a Michelson contrast
    (max - min) / (max + min) of at least RESOLVED_CONTRAST; elements narrower than two pixels
    of the image cannot be resolved (Nyquist) and count as unresolved. Returns
    ``resolved_bar_width_um`` (None when no element is), the element count resolved, and the
    per-element contrasts."""
    if not target.elements:
        return {"resolved_bar_width_um": None, "resolved_elements": 0, "contrasts": []}
    pixels = image.shape[0]
    pixel = field_of_view_m / pixels
    contrasts, finest, count = [], None, 0
    for element in target.elements:
        rows, columns = _box_pixels(element["box_m"], pixels, field_of_view_m)
        patch = image[rows, columns]
        if element["bar_width_m"] < 2 * pixel or min(patch.shape, default=0) < 2:
            contrasts.append(0.0)
            continue
        profile = patch.mean(axis=0 if element["orientation"] == "vertical bars" else 1)
        high, low = float(profile.max()), float(profile.min())
        contrast = (high - low) / (high + low) if high + low > 0 else 0.0
        contrasts.append(contrast)
        if contrast >= RESOLVED_CONTRAST:
            count += 1
            width = element["bar_width_m"]
            finest = width if finest is None else min(finest, width)
    return {"resolved_bar_width_um": None if finest is None else finest * 1e6,
            "resolved_elements": count, "contrasts": contrasts}


def image_metrics(image: np.ndarray, ideal: np.ndarray, mask: Optional[np.ndarray] = None
                  ) -> dict:
    """SSIM and PSNR (dB) of ``image`` against ``ideal`` (scikit-image, data range 1), over the
    bounding box of ``mask``."""
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    image = np.asarray(image, float)
    ideal = np.asarray(ideal, float)
    if image.shape != ideal.shape:
        raise ValueError(f"image {image.shape} and ideal {ideal.shape} differ in shape")
    if mask is not None and np.any(mask):
        rows = np.flatnonzero(mask.any(axis=1))
        columns = np.flatnonzero(mask.any(axis=0))
        image = image[rows[0]:rows[-1] + 1, columns[0]:columns[-1] + 1]
        ideal = ideal[rows[0]:rows[-1] + 1, columns[0]:columns[-1] + 1]
    ssim = float(structural_similarity(ideal, image, data_range=1.0))
    if np.array_equal(image, ideal):
        psnr = float("inf")
    else:
        psnr = float(peak_signal_noise_ratio(ideal, image, data_range=1.0))
    return {"ssim": ssim, "psnr_db": psnr}


def star_mtf(image: np.ndarray, target: Target, field_of_view_m: float, *,
             mask: Optional[np.ndarray] = None, rings: int = 64) -> dict:
    """The modulation transfer function read off an image of a Siemens star (ISO 12233's
    star method, simplified): along a ring of radius r the star is a square wave of ``spokes``
    periods, spatial frequency f = spokes / (2 pi r); the image's modulation there is its
    fundamental's amplitude over its mean (the ring's Fourier coefficient at ``spokes``
    cycles, bilinear samples), divided by the target's own, 4 / pi (a 0-1 square wave's
    fundamental 2 / pi over its mean 1/2). Rings run from two image pixels per spoke period
    (Nyquist) out to 95 % of the star's radius, kept where the ring lies inside ``mask`` (the
    pattern's field).

    Returns ``frequency_cycles_per_um`` and ``mtf`` (ascending frequency), ``mtf50_cycles_per_um``
    (the lowest frequency where the MTF falls to 0.5, interpolated linearly; None when it stays
    above 0.5 up to the highest frequency read, or is below 0.5 already at the lowest, then
    given as the bound ``mtf50_below_cycles_per_um``) and ``mtf50_period_um`` (its period
    1 / f)."""
    if target.spokes is None or target.star_radius_m is None:
        raise ValueError(f"target {target.name!r} is not a Siemens star: the MTF is read off "
                         "the 'star' target")
    image = np.asarray(image, float)
    if image.ndim != 2 or image.shape[0] != image.shape[1] or image.shape[0] < 8:
        raise ValueError(f"image of shape {image.shape} is invalid: must be square, >= 8 px")
    if not np.all(np.isfinite(image)):
        raise ValueError("image has non-finite pixels")
    if not (isinstance(rings, (int, np.integer)) and 4 <= rings <= 4096):
        raise ValueError(f"rings = {rings!r} is invalid: must be an integer in 4..4096")
    fov = _check_fov(field_of_view_m)
    pixels = image.shape[0]
    pixel = fov / pixels
    spokes = target.spokes
    inner = 2.0 * pixel * spokes / (2.0 * np.pi)  # two pixels per spoke period
    outer = 0.95 * target.star_radius_m
    if not inner < outer:
        raise ValueError(f"the image's pixel ({pixel * 1e6:.3g} µm) is too coarse for a "
                         f"{spokes}-spoke star of radius {target.star_radius_m * 1e6:.3g} µm: "
                         "no ring has two pixels per spoke period")
    angles = 2.0 * np.pi * np.arange(MTF_RING_SAMPLES) / MTF_RING_SAMPLES
    fundamental = np.exp(-1j * spokes * angles)
    frequencies, values = [], []
    for radius in np.linspace(inner, outer, rings):
        x, y = radius * np.cos(angles), radius * np.sin(angles)
        # Pixel coordinates of (x, y): column from the left, row from the top (centres at +0.5).
        columns = (x + fov / 2) / pixel - 0.5
        rows = (fov / 2 - y) / pixel - 0.5
        if mask is not None:
            inside = np.asarray(mask, bool)[np.clip(np.round(rows).astype(int), 0, pixels - 1),
                                            np.clip(np.round(columns).astype(int), 0,
                                                    pixels - 1)]
            if not inside.all():
                continue
        ring = ndimage.map_coordinates(image, [rows, columns], order=1, mode="nearest")
        mean = float(ring.mean())
        if mean <= 0:
            continue
        amplitude = 2.0 * abs(np.mean(ring * fundamental))
        frequencies.append(spokes / (2.0 * np.pi * radius))
        values.append(amplitude / mean / (4.0 / np.pi))
    if not frequencies:
        raise ValueError("no ring of the star lies inside the image's field")
    order = np.argsort(frequencies)
    frequency = np.asarray(frequencies)[order]
    mtf = np.asarray(values)[order]
    mtf50 = None
    below = np.flatnonzero(mtf < 0.5)
    if below.size and below[0] > 0:
        k = below[0]
        # Linear between the last ring above 0.5 and the first below it.
        f0, f1, m0, m1 = frequency[k - 1], frequency[k], mtf[k - 1], mtf[k]
        mtf50 = float(f0 + (m0 - 0.5) * (f1 - f0) / (m0 - m1))
    # Below 0.5 from the lowest frequency read on: MTF50 lies below the star's range (a
    # bound, not a value: None, and the bound reported).
    below_range = bool(below.size and below[0] == 0)
    return {"frequency_cycles_per_um": frequency * 1e-6, "mtf": mtf,
            "mtf50_cycles_per_um": None if mtf50 is None else mtf50 * 1e-6,
            "mtf50_period_um": None if mtf50 is None else 1e6 / mtf50,
            "mtf50_below_cycles_per_um": float(frequency[0]) * 1e-6 if below_range else None}
