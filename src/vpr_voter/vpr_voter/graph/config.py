"""The live graph as data: which nodes run, under which names, with which parameters.

One description, two front ends: `vpr-launch CONFIG.yaml` starts its nodes as processes and
`ros2 launch vpr_voter ensemble.launch.py` as launch_ros Nodes. `build(config)` turns a config
(launch/corridor.yaml) into a Graph of NodeSpecs: unique node names, one namespace for all, every
replayed (precomputed) technique labelled with the reference set read from the map bag, and who
plays the queries:

- `player: vpr-play` (default): the `play` node of vpr_voter decodes the bag's queries and publishes
  sensor_msgs/Image once every technique has subscribed;
- `player: ros2bag`: no player node; the techniques subscribe to the bag's own query topic
  (`compressed: true` for a bag of sensor_msgs/CompressedImage, as the bundled ones are) and
  `Graph.ros2_bag_play` is the `ros2 bag play` command that feeds them.

Config keys (paths relative to the working directory, else to the config's folder):

    bag: bags/corridor              the dataset or query bag to play
    map: bags/corridor              map bag of the live techniques' reference images (default: bag)
    ballots: bags/corridor_ballots  ballots bag the precomputed techniques replay (their matrix_path)
    namespace: /robot1              namespace of every node (default: none); the nodes' topics are
                                    relative, so all of them move but /diagnostics
    player: vpr-play                or ros2bag
    rate: 10                        frames per second (vpr-play)
    techniques:                     one technique node each: its ROS parameters, plus `node` (node
      - {technique: hog}            name) and `remappings` ({from: to}) when wanted
      - {technique: precomputed, label: NetVLAD}
    voter: {rule: condorcet, timeout: 2.0}
    start_timeout: 600              vpr-launch: seconds at most for the nodes to be ready (else it stops)
    drain: 4.0                      vpr-launch: seconds left for the last decisions after the bag
    stop_timeout: 10                vpr-launch: seconds between SIGINT and SIGKILL

A node parameter that names a file or folder (`Param.path` in the node's table: a map, weights, a
calibration or record file, a cache folder...) is relative like the keys above: a relative value holding
'/' that names nothing in the working directory but something under the config's folder is made absolute.
Every other value (a `label`, a `reference_set` such as campus/ref, a topic) is passed as the config gives it.
`parse_config` checks a config and gives it typed (`Config`); `build` makes its Graph.

Defaults the graph fills in: a live technique's `reference` is the map; a precomputed one's
`matrix_path` is the ballots bag and its `reference_set` the map's; `image_qos` is reliable (both
players publish reliably, so no frame is lost); the voter's `voters` are the techniques' ballot names
(two techniques of one ballot name are refused) and its `reference` is the map. Node names: `node`,
else the ballot `name`, else `replay_<label>` for a precomputed technique, else the technique; two
nodes of one name are refused.
"""
from __future__ import annotations

import copy
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml
from rosbags.rosbag2 import Reader, ReaderError

from vpr_msgs_py.bags import BagError, is_bag, read_messages, topics_of
from vpr_msgs_py.dataset import BALLOT_TOPIC
from vpr_msgs_py.parameters import STANDARD_PARAMETERS, Param, ParameterError, by_name, check, renamed_refusal
from vpr_technique_nodes.registry import TECHNIQUES
from vpr_technique_nodes.technique_interface import technique_parameters
from vpr_voter.node.interface import RENAMED_PARAMETERS, VOTER_PARAMETERS

PLAYERS = ("vpr-play", "ros2bag")
CONFIG_KEYS = ("bag", "map", "ballots", "namespace", "player", "rate", "techniques", "voter", "start_timeout",
               "drain", "stop_timeout")
GRAPH_KEYS = ("node", "remappings")  # per-node keys that are not ROS parameters

# (package, executable) -> the module whose main() it runs (the console_scripts of src/*/setup.cfg)
MODULES = {
    ("vpr_technique_nodes", "technique"): "vpr_technique_nodes.technique_node",
    ("vpr_voter", "voter"): "vpr_voter.node.voter_node",
    ("vpr_voter", "play"): "vpr_voter.graph.player",
}
TECHNIQUE = ("vpr_technique_nodes", "technique")
VOTER = ("vpr_voter", "voter")
PLAYER = ("vpr_voter", "play")
PLAYER_NAME = "vpr_play"

# What a dataset bag holds (vpr_msgs_py.dataset), found by type and name so that the graph reads the
# topics the bag really has.
REFERENCE_TYPE = "vpr_msgs/msg/ReferenceImage"
BALLOT_TYPE = "vpr_msgs/msg/Ballot"
QUERY_TYPES = {"vpr/query/image/compressed": "sensor_msgs/msg/CompressedImage", "vpr/query/image": "sensor_msgs/msg/Image"}

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class GraphError(ValueError):
    """A config that does not describe a runnable graph; the message says what to change."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: what `ros2 run PACKAGE EXECUTABLE ARGUMENTS --ros-args ...` starts."""

    package: str
    executable: str
    name: str
    namespace: str = ""  # "" (none) or an absolute namespace such as /robot1
    parameters: dict[str, Any] = field(default_factory=dict)
    remappings: tuple[tuple[str, str], ...] = ()
    arguments: tuple[str, ...] = ()

    @property
    def module(self) -> str:
        """The Python module whose main() this executable runs."""
        return MODULES[(self.package, self.executable)]

    @property
    def full_name(self) -> str:
        return f"{self.namespace}/{self.name}"


@dataclass(frozen=True)
class Graph:
    """The technique nodes, the voter and the player (None when `ros2 bag play` plays the bag)."""

    techniques: tuple[NodeSpec, ...]
    voter: NodeSpec
    player: NodeSpec | None
    bag: str
    reference_set: str
    ros2_bag_play: tuple[str, ...] = ()  # the command that plays the queries when player is ros2bag
    start_timeout: float = 600.0
    drain: float = 3.0
    stop_timeout: float = 10.0

    @property
    def nodes(self) -> tuple[NodeSpec, ...]:
        return (*self.techniques, self.voter, *((self.player,) if self.player else ()))

    @property
    def ballot_topic(self) -> str:
        """The absolute topic the voter takes ballots from (a relative name resolves in its namespace)."""
        topic = str(self.voter.parameters.get("ballot_topic") or BALLOT_TOPIC.lstrip("/"))
        return topic if topic.startswith("/") else resolved_topic(self.voter.namespace, topic)


def load_config(path: str | Path) -> dict[str, Any]:
    """The config mapping of a YAML file."""
    path = Path(path)
    try:
        config = yaml.safe_load(path.read_text())
    except OSError as error:
        raise GraphError(f"cannot read the config {path}: {error.strerror}") from error
    except yaml.YAMLError as error:
        raise GraphError(f"config {path} is not valid YAML: {error}") from error
    if not isinstance(config, dict):
        raise GraphError(f"config {path} must be a mapping (bag:, techniques:, voter: ...), not {type(config).__name__}")
    return config


def with_overrides(config: Mapping[str, Any], *, bag: str = "", ballots: str = "", rule: str = "", rate: str | float = "",
                   namespace: str | None = None, player: str = "", record: str = "") -> dict[str, Any]:
    """A copy of `config` with the values a front end was given (empty ones keep the config's).
    Paths given here are relative to the working directory."""
    config = copy.deepcopy(dict(config))
    for key, value in (("bag", bag), ("ballots", ballots)):
        if value:
            config[key] = os.path.abspath(os.path.expanduser(str(value)))
    if rate != "":
        config["rate"] = rate
    if namespace is not None and namespace != "":
        config["namespace"] = namespace
    if player:
        config["player"] = player
    voter = dict(config.get("voter") or {})
    if rule:
        voter["rule"] = rule
    if record:
        voter["record"] = record
    config["voter"] = voter
    return config


@dataclass(frozen=True)
class NodeConfig:
    """A technique's or the voter's entry of a config, checked: its node name, its ROS parameters (declared by
    the node and valid in its table, path parameters resolved), its remappings."""

    what: str  # how messages name the entry: "technique #2 (precomputed NetVLAD)", "the voter"
    name: str
    parameters: dict[str, Any]
    remappings: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Config:
    """A config checked by `parse_config` (the keys of the module's docstring): bags as absolute paths
    (`ballots` "" when none), the namespace normalised, numbers as floats, node names unique."""

    bag: str
    map: str
    ballots: str
    namespace: str
    player: str
    rate: float
    techniques: tuple[NodeConfig, ...]
    voter: NodeConfig
    start_timeout: float = Graph.start_timeout
    drain: float = Graph.drain
    stop_timeout: float = Graph.stop_timeout


def parse_config(config: Mapping[str, Any], base: str | Path = ".") -> Config:
    """The typed config of a config mapping, or GraphError saying what to change; `base` is the folder
    relative paths may also be relative to (the config's). Reads no bag beyond its existence."""
    base = Path(base)
    unknown = sorted(set(config) - set(CONFIG_KEYS))
    if unknown:
        raise GraphError(f"unknown config key(s) {', '.join(unknown)}; valid keys: {', '.join(CONFIG_KEYS)}")
    if not config.get("bag"):
        raise GraphError("the config names no bag: set `bag:` (or bag:=) to a dataset bag written by vpr-import")
    bag = _bag_path("bag", config["bag"], base)
    map_bag = _bag_path("map", config["map"], base) if config.get("map") else bag
    ballots = _bag_path("ballots", config["ballots"], base) if config.get("ballots") else ""
    namespace = normalise_namespace(str(config.get("namespace") or ""))
    player = str(config.get("player") or "vpr-play")
    if player not in PLAYERS:
        raise GraphError(f"unknown player {player!r}; valid: {', '.join(PLAYERS)}")
    rate = _number("rate", config.get("rate", 10))
    entries = config.get("techniques") or []
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise GraphError("`techniques:` must be a list of mappings, one per technique node ({technique: hog, ...})")
    if not entries:
        raise GraphError("the config lists no techniques: add at least one under `techniques:`")
    used: dict[str, str] = {}  # node name -> which entry
    ballots_by: dict[str, str] = {}  # ballot technique name -> which entry
    techniques = tuple(_technique_entry(number, entry, base, used, ballots_by)
                       for number, entry in enumerate(entries, 1))
    voter = _voter_entry(config.get("voter") or {}, base, used)
    if player == "vpr-play":
        _unique(PLAYER_NAME, "the player", used)
    return Config(bag, map_bag, ballots, namespace, player, rate, techniques, voter,
                  start_timeout=_number("start_timeout", config.get("start_timeout", Graph.start_timeout)),
                  drain=_number("drain", config.get("drain", Graph.drain)),
                  stop_timeout=_number("stop_timeout", config.get("stop_timeout", Graph.stop_timeout)))


def build(config: Mapping[str, Any], base: str | Path = ".") -> Graph:
    """The graph a config describes (`parse_config`, then `graph_of`); `base` is the folder relative config
    paths may also be relative to."""
    return graph_of(parse_config(config, base))


def graph_of(config: Config) -> Graph:
    """The graph of a checked config, with the defaults the module's docstring lists read from its bags."""
    query_topic, compressed = query_topic_of(config.bag)
    reference_set = reference_set_of(config.map)
    techniques = tuple(_technique_node(entry, config, reference_set, config.player == "ros2bag" and compressed)
                       for entry in config.techniques)
    voter_parameters = dict(config.voter.parameters)
    voter_parameters.setdefault("voters", [ballot_name(entry.parameters) for entry in config.techniques])
    voter_parameters.setdefault("reference", config.map)
    voter = NodeSpec(*VOTER, config.voter.name, config.namespace, voter_parameters, config.voter.remappings)
    play_node, command = None, ()
    if config.player == "vpr-play":
        play_node = NodeSpec(*PLAYER, PLAYER_NAME, config.namespace,
                             arguments=(config.bag, "--rate", _text(config.rate), "--wait-for", str(len(techniques))))
    else:
        command = ros2_bag_play_command(config.bag, query_topic, config.namespace)
    return Graph(techniques, voter, play_node, config.bag, reference_set, command, start_timeout=config.start_timeout,
                 drain=config.drain, stop_timeout=config.stop_timeout)


def technique_table(what: str, technique: Any) -> tuple[Param, ...]:
    """The parameters a technique node running `technique` declares (vpr_technique_nodes.technique_interface)."""
    if technique not in TECHNIQUES:
        raise GraphError(f"{what}: unknown technique {technique!r}; valid techniques: {', '.join(TECHNIQUES)}")
    return technique_parameters(str(technique))


def check_parameters(what: str, parameters: Mapping[str, Any], table: tuple[Param, ...],
                     renamed: Mapping[str, str] | None = None) -> None:
    """Refuse, as the node itself would at start, a parameter the node does not declare or a value its
    table refuses (a rule or technique name included), so that a bad config starts no process."""
    params = by_name(table)
    for name, value in parameters.items():
        if name in STANDARD_PARAMETERS:
            continue
        refusal = renamed_refusal([name], renamed or {})
        if refusal:
            raise GraphError(f"{what}: {refusal}")
        if name not in params:
            raise GraphError(f"{what}: unknown parameter {name!r}; valid: {', '.join(params)}, or the graph keys "
                             f"{', '.join(GRAPH_KEYS)}")
        try:
            check(params[name], value)
        except ParameterError as error:
            raise GraphError(f"{what}: {error}") from None


def ballot_name(parameters: Mapping[str, Any]) -> str:
    """The technique name a technique node's ballots carry: its `name`, else a precomputed one's `label`,
    else the technique (vpr_technique_nodes.technique_node)."""
    if parameters.get("name"):
        return str(parameters["name"])
    if parameters.get("technique") == "precomputed":
        return str(parameters.get("label") or "precomputed")
    return str(parameters.get("technique") or "hog")


def default_node_name(parameters: Mapping[str, Any]) -> str:
    """The ballot `name`, else `replay_<label>` for a precomputed technique, else the technique, as a
    valid node name (lower case, other characters as '_')."""
    if parameters.get("name"):
        base = str(parameters["name"])
    elif parameters.get("technique") == "precomputed":
        base = "replay_" + str(parameters.get("label") or "precomputed")
    else:
        base = str(parameters.get("technique") or "technique")
    name = re.sub(r"[^a-z0-9_]", "_", base.lower())
    return name if _NAME.fullmatch(name) else "_" + name


def normalise_namespace(namespace: str) -> str:
    """'' (no namespace) or an absolute namespace ('robot1' and '/robot1/' give '/robot1')."""
    stripped = namespace.strip().strip("/")
    if not stripped:
        return ""
    if not all(_NAME.fullmatch(token) for token in stripped.split("/")):
        raise GraphError(f"namespace {namespace!r} is not a ROS namespace: /-separated names of letters, digits and "
                         "'_', none starting with a digit (e.g. /robot1)")
    return "/" + stripped


def resolved_topic(namespace: str, topic: str) -> str:
    """The absolute topic a node in `namespace` subscribes to for the relative name `topic`."""
    return f"{namespace}/{topic.lstrip('/')}"


def ros2_bag_play_command(bag: str, topic: str, namespace: str) -> tuple[str, ...]:
    """`ros2 bag play` of the bag's queries only, from its first query (a dataset bag's map may have been
    recorded long before), remapped into `namespace` where the techniques subscribe."""
    command = ["ros2", "bag", "play", bag, "--topics", topic]
    offset = first_message_offset_s(bag, topic)
    if offset >= 1.0:
        command += ["--start-offset", f"{offset:.3f}"]
    target = resolved_topic(namespace, topic)
    if target != topic:
        command += ["--remap", f"{topic}:={target}"]
    return tuple(command)


def query_topic_of(bag: str) -> tuple[str, bool]:
    """The bag's query topic and whether it holds sensor_msgs/CompressedImage (preferred when both)."""
    topics = _topics(bag)
    for suffix, msgtype in QUERY_TYPES.items():
        for topic, found in topics.items():
            if topic.lstrip("/") == suffix and found == msgtype:
                return topic, msgtype.endswith("CompressedImage")
    raise GraphError(f"bag {bag} has no query images (/{' or /'.join(QUERY_TYPES)}); play a dataset or query bag "
                     "written by vpr-import")


def reference_set_of(bag: str) -> str:
    """The reference set of a map or dataset bag: that of its first reference image."""
    msg = _first(bag, REFERENCE_TYPE)
    if msg is None:
        raise GraphError(f"bag {bag} has no reference images ({REFERENCE_TYPE}); name a map with `map:` "
                         "(a dataset or map bag written by vpr-import)")
    return str(msg.reference_set)


def ballots_reference_set(bag: str) -> str | None:
    """The reference set the first ballot of a ballots bag names (None: the bag has no ballots)."""
    msg = _first(bag, BALLOT_TYPE)
    return None if msg is None else str(msg.reference_set)


def first_message_offset_s(bag: str, topic: str) -> float:
    """Seconds from the bag's start to its first message on `topic` (0 when it has none), floored to the ms."""
    try:
        with Reader(Path(bag)) as reader:
            start = reader.start_time
    except (OSError, ReaderError) as error:
        raise GraphError(f"cannot read the start time of bag {bag} from its metadata.yaml: {error}") from error
    first = _first_message(bag, [topic])
    return 0.0 if first is None else math.floor((first[0] - start) / 1e6) / 1e3


def resolve_paths(parameters: Mapping[str, Any], table: tuple[Param, ...], base: Path) -> dict[str, Any]:
    """The parameters with the value of each path parameter of `table` (`Param.path`) resolved (`resolve`);
    the others as they are."""
    paths = {p.name for p in table if p.path}
    return {name: resolve(value, base) if name in paths else value for name, value in parameters.items()}


def resolve(value: Any, base: Path) -> Any:
    """A relative path (a string holding '/') that exists relative to `base` (the config's folder) but not to
    the working directory, made absolute; any other value unchanged."""
    if isinstance(value, str) and "/" in value and not os.path.isabs(value) and not Path(value).exists():
        candidate = base / value
        if candidate.exists():
            return str(candidate.resolve())
    return value


def _technique_entry(number: int, entry: Mapping[str, Any], base: Path, used: dict[str, str],
                     ballots_by: dict[str, str]) -> NodeConfig:
    """Technique #number of the config, checked; its node name is added to `used` and its ballot name to
    `ballots_by` (each refused when taken)."""
    label = f" {entry['label']}" if entry.get("label") else ""
    what = f"technique #{number} ({entry.get('technique', '?')}{label})"
    parameters = {k: v for k, v in entry.items() if k not in GRAPH_KEYS}
    parameters.setdefault("technique", "hog")
    table = technique_table(what, parameters["technique"])
    check_parameters(what, parameters, table)
    ballot = ballot_name(parameters)
    if ballot in ballots_by:
        raise GraphError(f"{ballots_by[ballot]} and {what} would both cast ballots named {ballot!r}, which the "
                         "voter counts as one voter; give one of them another `name:`")
    ballots_by[ballot] = what
    name = _unique(entry.get("node") or default_node_name(parameters), what, used)
    return NodeConfig(what, name, resolve_paths(parameters, table, base), _remappings(entry, what))


def _voter_entry(entry: Any, base: Path, used: dict[str, str]) -> NodeConfig:
    """The config's `voter:` mapping, checked; its node name is added to `used`."""
    what = "the voter"
    if not isinstance(entry, dict):
        raise GraphError("`voter:` must be a mapping of the voter's parameters ({rule: condorcet, ...})")
    name = _unique(entry.get("node") or "voter", what, used)
    parameters = {k: v for k, v in entry.items() if k not in GRAPH_KEYS}
    check_parameters(what, parameters, VOTER_PARAMETERS, RENAMED_PARAMETERS)
    return NodeConfig(what, name, resolve_paths(parameters, VOTER_PARAMETERS, base), _remappings(entry, what))


def _technique_node(entry: NodeConfig, config: Config, reference_set: str, compressed: bool) -> NodeSpec:
    """The technique node of a checked entry, with the graph's defaults; `compressed`: whether it takes
    CompressedImage (`ros2 bag play` of a bag of them)."""
    parameters = dict(entry.parameters)
    parameters.setdefault("image_qos", "reliable")
    if parameters["technique"] == "precomputed":
        _replay_defaults(parameters, entry.what, config.ballots, reference_set, config.map)
    else:
        parameters.setdefault("reference", config.map)
    if "compressed" in parameters and bool(parameters["compressed"]) != compressed:
        raise GraphError(f"{entry.what} sets compressed: {parameters['compressed']}, but "
                         + ("`ros2 bag play` publishes this bag's queries as CompressedImage" if compressed else
                            "vpr-play publishes sensor_msgs/Image" if config.player == "vpr-play" else
                            "this bag's queries are raw sensor_msgs/Image")
                         + "; remove the key (the graph sets it)")
    if compressed:
        parameters["compressed"] = True
    return NodeSpec(*TECHNIQUE, entry.name, config.namespace, parameters, entry.remappings)


def _replay_defaults(parameters: dict[str, Any], what: str, ballots: str, reference_set: str, map_bag: str) -> None:
    if not parameters.get("matrix_path"):
        if not ballots:
            raise GraphError(f"{what} replays ballots but has no matrix_path and the config names no `ballots:` bag; "
                             "set one of them")
        parameters["matrix_path"] = ballots
    if parameters.get("reference_set"):
        return  # the config's word
    parameters["reference_set"] = reference_set
    matrix = str(parameters["matrix_path"])
    if is_bag(matrix):
        recorded = ballots_reference_set(matrix)
        if recorded is not None and recorded != reference_set:
            raise GraphError(f"{what}: the ballots in {matrix} are of reference set {recorded!r} but the map {map_bag} is "
                             f"{reference_set!r}; the voter fuses only ballots of one set: replay ballots of this map, "
                             "or set reference_set to say they are")


def _unique(name: str, what: str, used: dict[str, str]) -> str:
    name = str(name)
    if not _NAME.fullmatch(name):
        raise GraphError(f"{what}: {name!r} is not a ROS node name (letters, digits, '_'; not starting with a digit)")
    if name in used:
        raise GraphError(f"{used[name]} and {what} are both named {name!r}; give one of them `node:` (its node "
                         "name) or `name:` (the name its ballots carry)")
    used[name] = what
    return name


def _remappings(entry: Mapping[str, Any], what: str) -> tuple[tuple[str, str], ...]:
    remappings = entry.get("remappings") or {}
    if not isinstance(remappings, dict):
        raise GraphError(f"{what}: `remappings` must be a mapping {{from: to}}")
    return tuple((str(k), str(v)) for k, v in remappings.items())


def _bag_path(key: str, value: Any, base: Path) -> str:
    path = Path(str(value)).expanduser()
    candidates = [path] if path.is_absolute() else [Path.cwd() / path, base / path]
    for candidate in candidates:
        if is_bag(candidate):
            return os.path.abspath(candidate)
    where = " or ".join(str(c) for c in candidates)
    raise GraphError(f"{key} {value} is not a bag (a folder with metadata.yaml) at {where}")


def _topics(bag: str) -> dict[str, str]:
    try:
        return topics_of(bag)
    except BagError as error:
        raise GraphError(str(error)) from error


def _first(bag: str, msgtype: str) -> Any:
    """The first message of type `msgtype` in the bag, or None."""
    first = _first_message(bag, [t for t, found in _topics(bag).items() if found == msgtype])
    return None if first is None else first[1]


def _first_message(bag: str, topics: list[str]) -> tuple[int, Any] | None:
    """(log time ns, message) of the first message on `topics`, reading no further."""
    if not topics:
        return None
    messages = read_messages(bag, topics)
    try:
        return next(((t, msg) for _, t, msg in messages), None)
    except BagError as error:
        raise GraphError(str(error)) from error
    finally:
        messages.close()


def _number(key: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise GraphError(f"{key} must be a number, not {value!r}") from None
    if not math.isfinite(number) or number < 0:
        raise GraphError(f"{key} must be a finite number >= 0, not {value!r}")
    return number


def _text(number: float) -> str:
    return str(int(number)) if float(number).is_integer() else repr(float(number))
