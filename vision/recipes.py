"""Reel recipes: the core dimensions (Table 1 of the reel paper) and the detection settings.

The built-in recipes hold Table 1's core dimensions and the user settings of the paper's Tables 3 to 5
(pixel ranges on the full 2064x1544 image, re-derived for this cell's camera, see below); settings
the paper leaves unnamed for a reel take the values it gives for another one. A user recipe is a
YAML mapping of the same field names (lengths in metres, angles in degrees as the names say);
fields left out take the built-in values of its ``base`` reel type (default ``paper``)::

    reel: paper-wide
    base: paper
    core_outer_diameter: 0.085
    core_inner_diameter: 0.077
    min_major_axis_px: 300
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path


from cell.errors import ConfigError
from cell.yaml_io import read_yaml

REEL_TYPES = ("paper", "tags", "envelope")
METHODS = ("contour", "rbrown", "hough")


@dataclass(frozen=True)
class Recipe:
    """Everything the detector needs to know about one reel type.

    Attributes
    ----------
    reel : str
        Name of the reel type.
    core_outer_diameter, core_inner_diameter, thickness : float
        Core outer / inner diameter and reel thickness, m.
    methods : tuple of str
        Ellipse methods in the order they are tried (``contour``, ``rbrown``, ``hough``).
    prefer : str
        ``larger`` or ``smaller``: which RBrown candidate the paper takes for this reel.
    min_major_axis_px, max_major_axis_px : float
        Range of the full major-axis length of the core's outer border, full-resolution px.
    min_aspect_ratio, max_aspect_ratio : float
        Range of minor / major.
    rotation_deg, rotation_span_deg : float or None
        Expected major-axis angle to the image x axis and its tolerance, degrees; None: any.
    min_contour_area_px2, max_contour_area_px2 : float
        Area range of the contour method's closed contour, full-resolution px^2.
    max_goodness : float
        Largest mean algebraic-fit residual of a contour candidate, full-resolution px.
    min_edge_size_px : float
        Shortest edge fragment the edge methods use, full-resolution px.
    sigma0 : float
        First Gaussian blur before edge detection, px of the 480p copy.
    min_feat : int
        Fewest solid edge fragments the tuned edge detection must give.
    max_residual_px : float
        Largest RMS geometric residual of the refined full-resolution fit, px.
    min_support : float
        Smallest fraction of the refined ellipse's perimeter with an edge on it.
    axis_tolerance_deg : float
        Largest angle between the estimated core axis and the axis hint, degrees.
    hint_error_deg : float
        How far the axis hint may be from the truth, degrees (decides when the two pose solutions
        are too close to tell apart by the hint).
    winding_ratio_min, winding_ratio_max : float or None
        Range of the winding's darker fifth (just outside the core) over the annulus's median
        brightness: the paper winding is far brighter than the cardboard, the envelope film mostly
        not. Tells a reel of this type from a neighbouring one with the same core; None: no limit.
    both_borders : bool
        Accept only when both core borders refine and fit one circle pose, the outer border's
        radius fitted within 3 % of the core's (for reels whose outer border is faint and sits a
        little off, as the outer envelope's film against its core), and the annulus between them
        is evenly lit all round.
    max_axis_spread_deg, max_lateral_spread_m, max_axial_spread_m : float
        Largest RMS spread of the pose (axis, position across and along the viewing ray) under the
        refined fit's uncertainty.
    """

    reel: str
    core_outer_diameter: float
    core_inner_diameter: float
    thickness: float
    methods: tuple[str, ...]
    prefer: str = "larger"
    min_major_axis_px: float = 400.0
    max_major_axis_px: float = 1100.0
    min_aspect_ratio: float = 0.7
    max_aspect_ratio: float = 1.0
    rotation_deg: float | None = None
    rotation_span_deg: float | None = None
    min_contour_area_px2: float = 1.0e5
    max_contour_area_px2: float = 3.0e6
    max_goodness: float = 15.0
    min_edge_size_px: float = 100.0
    sigma0: float = 4.0
    min_feat: int = 4
    max_residual_px: float = 1.2
    min_support: float = 0.5
    axis_tolerance_deg: float = 4.0
    hint_error_deg: float = 2.5
    both_borders: bool = False
    winding_ratio_min: float | None = None
    winding_ratio_max: float | None = None
    max_axis_spread_deg: float = 0.6
    max_lateral_spread_m: float = 0.0006
    max_axial_spread_m: float = 0.0015

    @property
    def radius_ratio(self) -> float:
        """Inner over outer core radius (< 1)."""
        return self.core_inner_diameter / self.core_outer_diameter

    def border_diameter(self, border: str) -> float:
        """Diameter, m, of the ``outer`` or ``inner`` core border."""
        return self.core_outer_diameter if border == "outer" else self.core_inner_diameter


# Table 1 dimensions; the settings of Tables 3 (paper), 4 (tags) and 5 (envelope). The paper's pixel
# ranges (major axis 400-1100 px paper, 1000-1400 px tags and envelope; contour area 3e5-3e6 px^2;
# rotation 70 +- 15 deg) belong to its camera and framing; here they are re-derived for this cell's
# camera (fx ~ 3486 px on 2064x1544) over working distances of 0.35 to 0.9 m, and the rotation
# filter is off (the ellipse's rotation follows from the taught framing, which the axis hint
# already checks more tightly).
_BUILTIN = {
    "paper": dict(core_outer_diameter=0.085, core_inner_diameter=0.077, thickness=0.100,
                  methods=("contour", "rbrown", "hough"), prefer="larger",
                  min_major_axis_px=300.0, max_major_axis_px=1000.0, min_aspect_ratio=0.7, max_aspect_ratio=1.0,
                  min_contour_area_px2=4.0e4, max_contour_area_px2=1.0e6, max_goodness=15.0,
                  winding_ratio_min=1.2),
    "tags": dict(core_outer_diameter=0.166, core_inner_diameter=0.158, thickness=0.030,
                 methods=("contour", "rbrown", "hough"), prefer="larger",
                 min_major_axis_px=600.0, max_major_axis_px=1800.0, min_aspect_ratio=0.7, max_aspect_ratio=1.0,
                 min_contour_area_px2=1.5e5, max_contour_area_px2=3.0e6, max_goodness=15.0,
                 min_support=0.4),  # a tag core close up overfills the frame: less of it is in view
    "envelope": dict(core_outer_diameter=0.085, core_inner_diameter=0.077, thickness=0.100,
                     methods=("hough", "rbrown"), prefer="smaller",
                     min_major_axis_px=300.0, max_major_axis_px=1000.0, min_aspect_ratio=0.7,
                     max_aspect_ratio=1.0, min_edge_size_px=100.0, sigma0=4.0, min_feat=4, both_borders=True,
                     winding_ratio_max=1.25,
                     min_support=0.45),  # its inner border shows on little more than half its perimeter
                                         # beside the lit tube wall; both borders and the far end check it
}


def builtin_recipe(reel: str) -> Recipe:
    """The built-in recipe of reel type ``reel`` (one of :data:`REEL_TYPES`); ConfigError if unknown."""
    if reel not in _BUILTIN:
        raise ConfigError(f"unknown reel type {reel!r}; expected one of {', '.join(REEL_TYPES)}")
    return Recipe(reel=reel, **_BUILTIN[reel])


def validate_recipe(recipe: Recipe, where: str = "recipe") -> Recipe:
    """Check the values of ``recipe``; ConfigError naming the first bad field. Returns ``recipe``."""
    def bad(name: str, why: str) -> ConfigError:
        return ConfigError(f"{where}: '{name}' {why}")

    for name in ("core_outer_diameter", "core_inner_diameter", "thickness"):
        v = getattr(recipe, name)
        if not 0.0 < v < 2.0:
            raise bad(name, f"must be a length in metres in (0, 2), got {v}")
    if recipe.core_inner_diameter >= recipe.core_outer_diameter:
        raise bad("core_inner_diameter", "must be smaller than core_outer_diameter")
    if not recipe.methods or any(m not in METHODS for m in recipe.methods) or len(set(recipe.methods)) != len(
            recipe.methods):
        raise bad("methods", f"must be a list of distinct names from {', '.join(METHODS)}")
    if recipe.prefer not in ("larger", "smaller"):
        raise bad("prefer", "must be 'larger' or 'smaller'")
    for lo, hi in (("min_major_axis_px", "max_major_axis_px"), ("min_aspect_ratio", "max_aspect_ratio"),
                   ("min_contour_area_px2", "max_contour_area_px2")):
        if not 0.0 < getattr(recipe, lo) <= getattr(recipe, hi):
            raise bad(lo, f"must be positive and at most {hi}")
    if recipe.max_aspect_ratio > 1.0:
        raise bad("max_aspect_ratio", "must be at most 1 (minor over major)")
    if (recipe.rotation_deg is None) != (recipe.rotation_span_deg is None):
        raise bad("rotation_span_deg", "must be given together with rotation_deg")
    if recipe.rotation_span_deg is not None and not 0.0 < recipe.rotation_span_deg <= 90.0:
        raise bad("rotation_span_deg", "must be in (0, 90] degrees")
    for name in ("max_goodness", "min_edge_size_px", "sigma0", "max_residual_px", "axis_tolerance_deg",
                 "hint_error_deg", "max_axis_spread_deg", "max_lateral_spread_m", "max_axial_spread_m"):
        if not getattr(recipe, name) > 0.0:
            raise bad(name, "must be positive")
    for name in ("winding_ratio_min", "winding_ratio_max"):
        v = getattr(recipe, name)
        if v is not None and not v > 0.0:
            raise bad(name, "must be positive (or null for no limit)")
    if (recipe.winding_ratio_min is not None and recipe.winding_ratio_max is not None
            and recipe.winding_ratio_min > recipe.winding_ratio_max):
        raise bad("winding_ratio_min", "must be at most winding_ratio_max")
    if not 0.0 < recipe.min_support <= 1.0:
        raise bad("min_support", "must be in (0, 1]")
    if int(recipe.min_feat) != recipe.min_feat or recipe.min_feat < 1:
        raise bad("min_feat", "must be a positive integer")
    return recipe


def recipe_from_dict(doc: dict, where: str = "recipe") -> Recipe:
    """A recipe from a mapping of field names (see the module docstring); ConfigError naming the field."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{where}: a recipe must be a YAML mapping")
    base = doc.get("base", "paper")
    if base not in _BUILTIN:
        raise ConfigError(f"{where}: 'base' must be one of {', '.join(REEL_TYPES)}, got {base!r}")
    known = {f.name: f for f in dataclasses.fields(Recipe)}
    values = {"reel": base, **_BUILTIN[base]}
    for key, value in doc.items():
        if key == "base":
            continue
        if key not in known:
            raise ConfigError(f"{where}: unknown field '{key}'")
        if key == "reel":
            if not isinstance(value, str) or not value:
                raise ConfigError(f"{where}: 'reel' must be a non-empty name")
        elif key == "methods":
            if not isinstance(value, list) or not all(isinstance(m, str) for m in value):
                raise ConfigError(f"{where}: 'methods' must be a list of method names")
            value = tuple(value)
        elif key == "prefer":
            if not isinstance(value, str):
                raise ConfigError(f"{where}: 'prefer' must be 'larger' or 'smaller'")
        elif key == "both_borders":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}: 'both_borders' must be true or false")
        elif value is None and key in ("rotation_deg", "rotation_span_deg", "winding_ratio_min",
                                       "winding_ratio_max"):
            pass
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: '{key}' must be a number, got {value!r}")
        else:
            value = int(value) if key == "min_feat" and float(value).is_integer() else float(value)
        values[key] = value
    return validate_recipe(Recipe(**values), where)


def load_recipe(path: str | Path) -> Recipe:
    """Read a user recipe YAML file; ConfigError naming the file and the field."""
    path = Path(path)
    return recipe_from_dict(read_yaml(path, "recipe file"), str(path))
