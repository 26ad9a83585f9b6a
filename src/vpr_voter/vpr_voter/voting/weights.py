"""Per-technique voter weights: parsed from 'name=value,...' or from a YAML/JSON file {name: value}.

A technique without a weight gets 1. The calibration of `vpr-evaluate --calibrate` writes such a file.
A file that does not fit is refused with its path and the line at fault, never with its keys or values:
the refusal goes back to whoever set the parameter, who may not be allowed to read the file.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml


def _weight(value: Any) -> float | None:
    """The weight `value` stands for: a finite non-negative number, else None."""
    try:
        weight = float(value)
    except (TypeError, ValueError):
        return None
    return weight if math.isfinite(weight) and weight >= 0 and not isinstance(value, bool) else None


def _file_items(path: Path) -> list[tuple[str, float]]:
    """(technique, weight) of a YAML/JSON file, in its order. ValueError names the file and the line."""
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"weights file {path} is not UTF-8 text; write it as YAML or JSON") from None
    except OSError as error:
        reason = (error.strerror or type(error).__name__).lower()
        raise ValueError(f"weights file {path} cannot be read ({reason})") from None
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:  # an empty file: no weights
            return []
        if isinstance(node, yaml.MappingNode) and any(isinstance(k, yaml.ScalarNode) and k.value == "weights"
                                                      for k, _ in node.value):
            node = next(v for k, v in node.value if isinstance(k, yaml.ScalarNode) and k.value == "weights")
        if not isinstance(node, yaml.MappingNode):
            raise ValueError(f"weights file {path} must map technique names to weights: write technique: weight lines")
        items = []
        for key, value in node.value:
            where = f"weights file {path} line {key.start_mark.line + 1}"
            name = loader.construct_object(key, deep=True) if isinstance(key, yaml.ScalarNode) else None
            if not isinstance(name, str) or not name.strip():
                raise ValueError(f"{where}: the key is not a technique's name; write technique: weight")
            weight = _weight(loader.construct_object(value, deep=True)) if isinstance(value, yaml.ScalarNode) else None
            if weight is None:
                raise ValueError(f"{where}: the weight is not a finite non-negative number; write technique: weight")
            items.append((name, weight))
        return items
    except yaml.MarkedYAMLError as error:  # its text quotes the file: only the position goes on
        mark = error.problem_mark or error.context_mark
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ValueError(f"weights file {path} is not valid YAML or JSON{at}") from None
    except yaml.YAMLError:
        raise ValueError(f"weights file {path} is not valid YAML or JSON") from None
    finally:
        loader.dispose()


def parse_weights(text: str) -> dict[str, float]:
    """{technique: weight} of 'hog=1.5,sad=0.5', or of a YAML/JSON file named by `text` ('' = none)."""
    text = text.strip()
    if not text:
        return {}
    path = Path(text)
    if "=" not in text and path.suffix.lower() in (".yaml", ".yml", ".json"):
        if not path.is_file():
            raise ValueError(f"weights file {path} does not exist")
        return dict(_file_items(path))
    weights = {}
    for part in text.split(","):  # the caller's own text: quoted back
        name, sep, value = part.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"invalid weight {part!r}: write technique=weight, e.g. 'hog=1.5,sad=0.5'")
        try:
            weight = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"weight of {name.strip()!r} is not a number: {value!r}") from None
        if math.isnan(weight) or weight < 0 or math.isinf(weight):
            raise ValueError(f"weight of {name.strip()!r} must be finite and non-negative, got {weight}")
        weights[name.strip()] = weight
    return weights


def weights_for(techniques: Sequence[str], weights: Mapping[str, float]) -> list[float]:
    return [weights.get(t, 1.0) for t in techniques]


def write_weights(path: str | Path, weights: Mapping[str, float], comment: str = "") -> None:
    text = (f"# {comment}\n" if comment else "") + yaml.safe_dump({"weights": {k: float(v) for k, v in weights.items()}})
    Path(path).write_text(text)
