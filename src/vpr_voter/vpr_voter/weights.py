"""Per-technique voter weights: parsed from 'name=value,...' or from a YAML/JSON file {name: value}.

A technique without a weight gets 1. The calibration of `vpr-evaluate --calibrate` writes such a file.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence


def parse_weights(text: str) -> dict[str, float]:
    """{technique: weight} of 'hog=1.5,sad=0.5', or of a YAML/JSON file named by `text` ('' = none)."""
    text = text.strip()
    if not text:
        return {}
    path = Path(text)
    if "=" not in text and path.suffix.lower() in (".yaml", ".yml", ".json"):
        if not path.is_file():
            raise ValueError(f"weights file {path} does not exist")
        import yaml

        loaded = yaml.safe_load(path.read_text()) or {}
        if isinstance(loaded, dict) and "weights" in loaded:
            loaded = loaded["weights"]
        if not isinstance(loaded, dict):
            raise ValueError(f"weights file {path} must map technique names to weights")
        items = list(loaded.items())
    else:
        items = []
        for part in text.split(","):
            name, sep, value = part.partition("=")
            if not sep or not name.strip():
                raise ValueError(f"invalid weight {part!r}: write technique=weight, e.g. 'hog=1.5,sad=0.5'")
            items.append((name.strip(), value))
    weights = {}
    for name, value in items:
        try:
            weight = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"weight of {name!r} is not a number: {value!r}") from None
        if math.isnan(weight) or weight < 0 or math.isinf(weight):
            raise ValueError(f"weight of {name!r} must be finite and non-negative, got {weight}")
        weights[str(name)] = weight
    return weights


def weights_for(techniques: Sequence[str], weights: Mapping[str, float]) -> list[float]:
    return [weights.get(t, 1.0) for t in techniques]


def write_weights(path: str | Path, weights: Mapping[str, float], comment: str = "") -> None:
    import yaml

    text = (f"# {comment}\n" if comment else "") + yaml.safe_dump({"weights": {k: float(v) for k, v in weights.items()}})
    Path(path).write_text(text)
