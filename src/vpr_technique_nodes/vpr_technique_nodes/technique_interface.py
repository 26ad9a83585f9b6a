"""The technique node's ROS interface as data: its parameters (the common ones, then the chosen
technique's own, from the registry), its topics and its diagnostics."""
from __future__ import annotations

from vpr_msgs_py.parameters import Param, help_text
from vpr_msgs_py.topics import Topic
from vpr_technique_nodes import registry
from vpr_technique_nodes.featureless import MIN_CONTRAST, SMALL

IMAGE_TOPIC = "vpr/query/image"
COMPRESSED_IMAGE_TOPIC = "vpr/query/image/compressed"
IMAGE_QOS = ("sensor_data", "reliable")
# Frames a reliable image subscription keeps until the node takes them: the burst a publisher's history
# delivers after a stall (vpr-play keeps 300, 10 s at 30 frames/s) must fit, or its older frames are lost
# without a ballot (soak: 44 frames at once after a kill; keep last 10 lost all but the newest).
RELIABLE_IMAGE_DEPTH = 300

COMMON_PARAMETERS: tuple[Param, ...] = (
    Param("technique", "hog", "the VPR technique", choices=tuple(registry.TECHNIQUES), when="start"),
    Param("top_k", 20, "ids per ballot: the K the voter votes at (unless its ballot_depth is smaller)", minimum=1, maximum=100_000),
    Param("max_delay", 0.25, "seconds a frame may wait for the technique while a newer one waits behind it; "
          "older ones are skipped with an abstention (the technique is behind the camera)", minimum=0.0,
          maximum=3600.0),
    Param("min_contrast", MIN_CONTRAST, "grey levels: a frame whose contrast (standard deviation of its grey image "
          f"averaged to {SMALL[0]} x {SMALL[1]} pixels) is below it is featureless, an abstention (0: every frame "
          "is ranked; a ranking whose two best scores tie is an abstention still)", minimum=0.0, maximum=255.0),
    Param("reference", "", "map: a dataset or map bag, or a folder of images (not needed by precomputed "
          "with a matrix)", when="configure", path=True),
    Param("reference_set", "", "name of the map in ballots (empty: the bag's, or PARENT/FOLDER)", when="configure"),
    Param("image_topic", "", f"query images (empty: {IMAGE_TOPIC}, or {COMPRESSED_IMAGE_TOPIC} when compressed)",
          when="configure"),
    Param("compressed", False, "subscribe sensor_msgs/CompressedImage (as `ros2 bag play` of the bundled bags "
          "publishes) instead of Image", when="configure"),
    Param("image_qos", "sensor_data", "image subscription QoS: sensor_data (best effort) or reliable (no frame "
          "lost from a reliable publisher such as vpr-play or ros2 bag play)", choices=IMAGE_QOS, when="configure"),
    Param("ballot_topic", "vpr/ballots", "where ballots go (vpr_msgs/Ballot)", when="configure"),
    Param("device", "cpu", "cpu or cuda[:N], for the torch techniques", when="configure"),
    Param("cache_dir", "", "descriptor cache folder (empty: ~/.cache/vpr-ensemble/descriptors; 'none': no cache)",
          when="start", path=True),
    Param("name", "", "technique name the ballots carry (empty: the technique's)", when="configure"),
    Param("autostart", True, "configure and activate at start (false: wait for a lifecycle manager)", when="start"),
)


# Technique parameters that name a file: read only, so that no node on the ROS domain can point a running
# technique at another file (the map, `reference`, may be swapped by a lifecycle manager while unconfigured).
FILE_PARAMETERS = ("weights", "matrix_path", "vocabulary", "model")


def own_parameters(technique: str) -> tuple[Param, ...]:
    """The technique's own parameters, with the published defaults of the registry."""
    _, defaults = registry.TECHNIQUES[technique]
    return tuple(Param(name, tuple(default) if isinstance(default, list) else default,
                       f"{technique}'s own parameter", when="start" if name in FILE_PARAMETERS else "configure",
                       path=name in FILE_PARAMETERS)
                 for name, default in defaults.items() if name != "device")


def technique_parameters(technique: str) -> tuple[Param, ...]:
    """Every parameter a node running `technique` declares."""
    return COMMON_PARAMETERS + own_parameters(technique)


def help_epilog() -> str:
    """--help: the common parameters, then each technique's own."""
    own = "\n".join(f"  {name:<14}{', '.join(f'{p.name} ({p.default_text()})' for p in own_parameters(name)) or '-'}"
                    for name in registry.TECHNIQUES)
    return help_text(COMMON_PARAMETERS) + "\n\nEach technique's own parameters (read at configure):\n" + own


TECHNIQUE_TOPICS: tuple[Topic, ...] = (
    Topic(IMAGE_TOPIC, "sensor_msgs/msg/Image", "subscribes", "sensor_data (best effort), or reliable, "
          f"keep last {RELIABLE_IMAGE_DEPTH} (image_qos)", "query images (parameter image_topic); with compressed:=true "
          f"`{COMPRESSED_IMAGE_TOPIC}`, sensor_msgs/msg/CompressedImage"),
    Topic("vpr/ballots", "vpr_msgs/msg/Ballot", "publishes", "reliable, keep last 100",
          "one ballot per image, its header copied; an empty ballot (abstention) for a frame it skipped, "
          "could not read or found featureless (parameter ballot_topic)"),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "publishes", "reliable, keep last 10",
          "1 Hz: frames received, answered, featureless, skipped (behind by more than max_delay), failed; "
          "compute time"),
)
