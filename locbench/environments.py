"""Defaults that depend on where a dataset was recorded, 'outdoor' or 'indoor' (no numpy needed).

The one place for: the environment a fit runs in, the place-recognition radii (recall radius 25 m
outdoors, 1 m indoors) and a method's environment-dependent parameter defaults.
"""

from __future__ import annotations

from typing import Any, Mapping

ENVIRONMENTS = ("outdoor", "indoor")
DEFAULT_ENVIRONMENT = "outdoor"

# Place-recognition radii (m) outdoors: a retrieved map frame within `recall_radius_m` of the
# query is a correct place; training positives lie within `positive_radius_m`, negatives beyond
# `negative_radius_m` (PointNetVLAD's Oxford protocol).
OUTDOOR_RADII: dict[str, float] = {"recall_radius_m": 25.0, "positive_radius_m": 10.0, "negative_radius_m": 25.0}
INDOOR_RADIUS_SCALE = 0.04  # indoors: 1.0 / 0.4 / 1.0 m, for a 4 m x 5 m room


def retrieval_radii(environment: str, scale: float | None = None) -> dict[str, float]:
    """Place-recognition radii (m): 25 / 10 / 25 outdoors (recall / positive / negative); indoors
    (or with an explicit `scale`) the outdoor radii times `scale`, default 0.04 (1.0 / 0.4 / 1.0 m)."""
    if environment == "outdoor" and scale is None:
        return dict(OUTDOOR_RADII)
    factor = INDOOR_RADIUS_SCALE if scale is None else float(scale)
    return {k: round(v * factor, 6) for k, v in OUTDOOR_RADII.items()}


def recall_radius_m(metadata: Mapping[str, Any], environment: str) -> float:
    """The dataset's `recall_radius_m` (m) when its metadata has one, else the environment's default."""
    return float(metadata.get("recall_radius_m", retrieval_radii(environment)["recall_radius_m"]))


def place_radii(metadata: Mapping[str, Any], environment: str) -> tuple[float, float, float]:
    """(positive, negative, recall) radii in metres: the dataset metadata's where given; a missing
    positive / negative radius scales with the recall radius as outdoors (10 / 25 and 25 / 25)."""
    recall = recall_radius_m(metadata, environment)
    positive = float(metadata.get("positive_radius_m", recall * OUTDOOR_RADII["positive_radius_m"]
                                  / OUTDOOR_RADII["recall_radius_m"]))
    negative = float(metadata.get("negative_radius_m", recall))
    return positive, negative, recall


def fit_environment(map_sequences: list, metadata: Mapping[str, Any]) -> str:
    """The environment a fit runs in: the dataset metadata's when it names one, else the first map
    sequence's, else 'outdoor'. (`FitContext.environment_for` is this, for plugins.)"""
    if metadata.get("environment"):
        return str(metadata["environment"])
    return map_sequences[0].environment if map_sequences else DEFAULT_ENVIRONMENT


def environment_defaults(config: Any, table: Mapping[str, Mapping[str, float]],
                         environment: str) -> dict[str, float]:
    """Each parameter of `table[environment]` (the 'outdoor' row for an unknown environment): the
    config's value where it is set (not None), else the table's default. Order: the table row's."""
    defaults = table.get(environment, table[DEFAULT_ENVIRONMENT])
    return {key: float(getattr(config, key) if getattr(config, key) is not None else default)
            for key, default in defaults.items()}
