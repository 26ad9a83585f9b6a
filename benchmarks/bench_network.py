"""The live graph across hosts: the player, each technique node and the voter in their own network
namespaces, joined by veth pairs to a bridge, over links that misbehave (needs root).

Hosts (namespaces `vprnet-PID-HOST`, addresses 10.231.0.0/24 that exist only inside them; no other
interface or route of the machine is touched): `player` (10.231.0.1), `voter` (10.231.0.2) and
`t0`..`t7` (10.231.0.11..) each running one `precomputed` technique node replaying one of the paper's
eight techniques (bags/corridor_ballots, as bench_voter.py). Every host has one veth to a bridge in
the namespace `vprnet-PID-switch`.

Links: a tbf rate limit (default 20 Mbit/s, both directions) on the technique and voter links. Each
technique host receives the image stream (160x120 rgb8 at 30 frames/s: 13.8 Mbit/s) and sends its
ballots; the player's link carries one copy per technique (8 x 13.8 Mbit/s) and is not limited
unless --player-rate-mbit says so. Outages: `ip link set ... down` on the bridge side of one link for
0.5 s every 10 s, the links taken in turn from --outage-targets. netem delay and loss are added where
the kernel has netem; where it has not (tc: "Specified qdisc kind is unknown") the run says so.

Discovery: Fast DDS is given an XML profile per host (FASTRTPS_DEFAULT_PROFILES_FILE): UDPv4 only
(no shared-memory transport, which would bypass the links between namespaces of one machine), the
host's veth address as the only interface, and every host's address as initial peers (unicast
discovery, no multicast route needed); ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET so that rmw_fastrtps
leaves that profile alone.

Prints frames sent, decided, ballots lost and late, latency p50/p99 (image publish on the player's
host -> PlaceMatch on the voter's host, and the voter's own decision_latency), and per outage the
frames sent around it (from 1 s before to 1 s after) without a decision or with missing voters.

    sudo python benchmarks/bench_network.py [--duration 60] [--rate 30] [--rate-mbit 20] [--image-qos reliable]
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vpr_msgs_py.diagnostics import BALLOTS_OF

from _graph import (BALLOTS_BAG, EIGHT, IMAGES_BAG, Processes, diagnostic_values, first_image, frame_index, monitor_argv,
                    node_argv, percentile, played_frames, read_records, send_times, status_of)

# The graph's command lines: today's node parameters and topics, in one place.
TECHNIQUE_MODULE, VOTER_MODULE, PLAYER_MODULE = "vpr_technique_nodes.technique_node", "vpr_voter.node.voter_node", "vpr_voter.graph.player"
TECHNIQUE_PARAMS = {"technique": "precomputed", "matrix_path": BALLOTS_BAG, "cycle": True, "reference_set": "corridor/ref",
                    "top_k": 20, "image_qos": "sensor_data"}  # + label:=NAME per node
# sensor_data, the node's default, is what techniques on other hosts should use: reliable images over a
# link they nearly fill collapse (resends into full queues); --image-qos reliable shows it.
VOTER_PARAMS = {"rule": "condorcet", "voters": EIGHT, "timeout": 0.5}
IMAGE_TOPIC, BALLOT_TOPIC, MATCH_TOPIC, DIAGNOSTICS_TOPIC = "/vpr/query/image", "/vpr/ballots", "/vpr/place_match", "/diagnostics"
IMAGE_QOS = ("reliable", "sensor_data")  # the values of the technique parameter image_qos

SUBNET = "10.231.0"
PREFIX = "vprnet"
AROUND_S = 1.0  # an outage's frames: sent from AROUND_S before it to AROUND_S after it


def run(command: list[str], check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True)
    if check and result.returncode:
        raise RuntimeError(f"{' '.join(command)}: {result.stderr.strip() or result.stdout.strip()}")
    return result


class Network:
    """Namespaces, veths and a bridge for `hosts` ({name: address}); removed by `close`, whatever happened."""

    def __init__(self, hosts: dict[str, str]) -> None:
        self.hosts = hosts
        self.switch = f"{PREFIX}-{os.getpid()}-switch"
        self.namespaces: list[str] = []

    def ns(self, host: str) -> str:
        return f"{PREFIX}-{os.getpid()}-{host}"

    def exec(self, namespace: str, *command: str, check: bool = True) -> subprocess.CompletedProcess:
        return run(["ip", "netns", "exec", namespace, *command], check)

    def prefix(self, host: str) -> list[str]:
        """Command prefix that runs a process on `host`."""
        return ["ip", "netns", "exec", self.ns(host)]

    def open(self) -> None:
        for namespace in [self.switch, *map(self.ns, self.hosts)]:
            run(["ip", "netns", "add", namespace])
            self.namespaces.append(namespace)
            self.exec(namespace, "ip", "link", "set", "lo", "up")
        self.exec(self.switch, "ip", "link", "add", "br0", "type", "bridge")
        self.exec(self.switch, "ip", "link", "set", "br0", "up")
        for host, address in self.hosts.items():
            run(["ip", "link", "add", "name", "veth0", "netns", self.ns(host), "type", "veth",
                 "peer", "name", self.port(host), "netns", self.switch])  # created inside the namespaces, never in the machine's
            self.exec(self.switch, "ip", "link", "set", self.port(host), "master", "br0")
            self.exec(self.switch, "ip", "link", "set", self.port(host), "up")
            self.exec(self.ns(host), "ip", "addr", "add", f"{address}/24", "dev", "veth0")
            self.exec(self.ns(host), "ip", "link", "set", "veth0", "up")

    @staticmethod
    def port(host: str) -> str:
        return f"p-{host}"[:15]

    def netem_available(self) -> tuple[bool, str]:
        """Whether `tc ... netem` works here, and tc's answer when it does not."""
        host = next(iter(self.hosts))
        result = self.exec(self.ns(host), "tc", "qdisc", "add", "dev", "veth0", "root", "netem", "delay", "1ms", check=False)
        if result.returncode:
            return False, result.stderr.strip()
        self.exec(self.ns(host), "tc", "qdisc", "del", "dev", "veth0", "root")
        return True, ""

    def shape(self, host: str, rate_mbit: float, queue_ms: float, netem: list[str]) -> None:
        """tbf at `rate_mbit` (0 = none) under optional netem arguments, on both ends of `host`'s link."""
        for namespace, device in ((self.ns(host), "veth0"), (self.switch, self.port(host))):
            tc = ["tc", "qdisc", "add", "dev", device]
            parent = ["root"]
            if netem:
                self.exec(namespace, *tc, "root", "handle", "1:", "netem", *netem)
                parent = ["parent", "1:1"]
            if rate_mbit:
                self.exec(namespace, *tc, *parent, "handle", "2:", "tbf", "rate", f"{rate_mbit}mbit", "burst", "32kb",
                          "latency", f"{queue_ms:g}ms")

    def link(self, host: str, up: bool) -> None:
        self.exec(self.switch, "ip", "link", "set", self.port(host), "up" if up else "down")

    def fastdds_profile(self, host: str, folder: Path, processes: int) -> Path:
        """The Fast DDS XML profile of `host` (see the module docstring)."""
        peers = "\n".join(f"          <locator><udpv4><address>{a}</address></udpv4></locator>" for a in self.hosts.values())
        path = folder / f"fastdds_{host}.xml"
        path.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>veth_udp</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>{processes + 4}</maxInitialPeersRange>
        <interfaceWhiteList><address>{self.hosts[host]}</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="vpr_bench_network" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>veth_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin><initialPeersList>
{peers}
        </initialPeersList></builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
""")
        return path

    def drops(self) -> dict[str, tuple[int, int]]:
        """Per host, (packets sent, packets dropped) by the qdiscs of its link: towards the host, from the host."""
        counts = {}
        for host in self.hosts:
            pair = []
            for namespace, device in ((self.switch, self.port(host)), (self.ns(host), "veth0")):
                text = self.exec(namespace, "tc", "-s", "qdisc", "show", "dev", device, check=False).stdout
                root = re.search(r"Sent \d+ bytes (\d+) pkt \(dropped (\d+)", text)  # the first (root) qdisc's
                pair.append((int(root.group(1)), int(root.group(2))) if root else (0, 0))
            counts[host] = tuple(pair)
        return counts

    def close(self) -> None:
        for namespace in reversed(self.namespaces):
            run(["ip", "netns", "del", namespace], check=False)  # its veth ends go with it
        self.namespaces.clear()


def remove_stale_namespaces() -> list[str]:
    """Namespaces of earlier runs whose process is gone (a run killed with SIGKILL cannot clean up)."""
    removed = []
    for line in run(["ip", "netns", "list"]).stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        parts = name.split("-")
        if len(parts) >= 3 and parts[0] == PREFIX and parts[1].isdigit() and not Path(f"/proc/{parts[1]}").exists():
            run(["ip", "netns", "del", name], check=False)
            removed.append(name)
    return removed


def interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def why_not_runnable() -> str:
    """'' when this machine can run the benchmark, else the reason."""
    if os.geteuid() != 0:
        return "needs root (network namespaces, veth pairs, tc); run it as root, e.g. sudo -E .venv/bin/python ..."
    for tool in ("ip", "tc"):
        if subprocess.run(["which", tool], capture_output=True).returncode:
            return f"needs `{tool}` (iproute2)"
    probe = f"{PREFIX}-{os.getpid()}-probe"
    result = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if result.returncode:
        return f"cannot create a network namespace: {result.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0, help="frames per second")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of playing")
    parser.add_argument("--rate-mbit", type=float, default=20.0, help="tbf rate of the technique and voter links (0 = none)")
    parser.add_argument("--player-rate-mbit", type=float, default=0.0, help="tbf rate of the player's link (0 = none)")
    parser.add_argument("--queue-ms", type=float, default=100.0, help="tbf latency: longest wait in a link's queue")
    parser.add_argument("--outage-every", type=float, default=10.0, help="seconds between link outages (0 = none)")
    parser.add_argument("--outage-s", type=float, default=0.5, help="seconds each outage lasts")
    parser.add_argument("--outage-targets", default="player,voter,technique",
                        help="links taken down in turn: player, voter, technique (the next technique host each time)")
    parser.add_argument("--image-qos", choices=IMAGE_QOS, default=TECHNIQUE_PARAMS["image_qos"],
                        help="the techniques' image subscription (default %(default)s, the node's default)")
    parser.add_argument("--delay-ms", type=float, default=20.0, help="netem delay per link end, where netem exists")
    parser.add_argument("--jitter-ms", type=float, default=5.0)
    parser.add_argument("--loss", type=float, default=0.5, help="netem loss per link end (%%), where netem exists")
    args = parser.parse_args()
    reason = why_not_runnable()
    if reason:
        print(f"bench_network: skipped: {reason}")
        return 0
    for name in remove_stale_namespaces():
        print(f"bench_network: removed the namespace {name} of an earlier run that was killed")
    hosts = {"player": f"{SUBNET}.1", "voter": f"{SUBNET}.2"}
    technique_host = {name: f"t{i}" for i, name in enumerate(EIGHT)}
    hosts.update({host: f"{SUBNET}.{11 + i}" for i, host in enumerate(technique_host.values())})
    network = Network(hosts)
    folder = Path(tempfile.mkdtemp(prefix="bench_network."))
    graph = Processes(folder)
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGHUP)}
    for sig in previous:
        signal.signal(sig, interrupt)  # clean up as on Ctrl-C
    outages: list[tuple[float, float, str]] = []
    try:
        network.open()
        netem_ok, netem_answer = network.netem_available()
        netem = (["delay", f"{args.delay_ms:g}ms", f"{args.jitter_ms:g}ms", "loss", f"{args.loss:g}%"]
                 if netem_ok and (args.delay_ms or args.loss) else [])
        for host in hosts:
            network.shape(host, args.player_rate_mbit if host == "player" else args.rate_mbit, args.queue_ms, netem)
        base = {k: v for k, v in os.environ.items() if k not in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS")}
        base.update(ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "89"), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                    RMW_IMPLEMENTATION="rmw_fastrtps_cpp", PYTHONUNBUFFERED="1")

        def env(host: str, processes: int) -> dict[str, str]:
            profile = str(network.fastdds_profile(host, folder, processes))
            return dict(base, FASTRTPS_DEFAULT_PROFILES_FILE=profile, FASTDDS_DEFAULT_PROFILES_FILE=profile)

        for name, host in technique_host.items():
            params = dict(TECHNIQUE_PARAMS, label=name, image_qos=args.image_qos)
            graph.start(name, node_argv(TECHNIQUE_MODULE, params, {"__node": name.lower()}),
                        env(host, 1), network.prefix(host))
        voter_env = env("voter", 2)
        graph.start("voter", node_argv(VOTER_MODULE, VOTER_PARAMS), voter_env, network.prefix("voter"))
        graph.start("voter_monitor", monitor_argv(folder / "voter_host.jsonl", ballots=BALLOT_TOPIC, matches=MATCH_TOPIC,
                                                  diagnostics=DIAGNOSTICS_TOPIC), voter_env, network.prefix("voter"))
        player_env = env("player", 2)
        graph.start("player_monitor", monitor_argv(folder / "player_host.jsonl", images=IMAGE_TOPIC), player_env,
                    network.prefix("player"))
        player = graph.start("player", [sys.executable, "-m", PLAYER_MODULE, str(IMAGES_BAG), "--rate", str(args.rate), "--loop",
                                        "--duration", str(args.duration), "--wait-for", str(len(EIGHT) + 1)],
                             player_env, network.prefix("player"))
        start = first_image(folder / "player_host.jsonl", player)
        targets = outage_targets(args.outage_targets, list(technique_host.values()))
        k = 1
        while player.poll() is None:
            due = start + k * args.outage_every if args.outage_every else float("inf")
            if time.time() >= due and due < start + args.duration - args.outage_s:
                host = targets[(k - 1) % len(targets)]
                down = time.time()
                network.link(host, False)
                time.sleep(args.outage_s)
                network.link(host, True)
                outages.append((down, time.time(), host))
                k += 1
            time.sleep(0.02)
        time.sleep(float(VOTER_PARAMS.get("timeout", 0.5)) + 3.0)  # the last frames' decisions
        drops = network.drops()
    except KeyboardInterrupt:
        print("bench_network: interrupted; cleaning up")
        return 130
    finally:
        graph.stop_all()
        network.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    report(args, folder, graph, outages, netem_ok, netem_answer, netem, drops)
    return 0


def outage_targets(spec: str, technique_hosts: list[str]) -> list[str]:
    """The links an outage takes down, in turn; "technique" stands for the next technique host."""
    targets, turn = [], 0
    for name in [x.strip() for x in spec.split(",") if x.strip()] * len(technique_hosts):
        if name == "technique":
            targets.append(technique_hosts[turn % len(technique_hosts)])
            turn += 1
        elif name in ("player", "voter"):
            targets.append(name)
        else:
            raise SystemExit(f"bench_network: unknown outage target {name!r}; use player, voter, technique")
    return targets


def report(args, folder: Path, graph: Processes, outages: list[tuple[float, float, str]], netem_ok: bool,
           netem_answer: str, netem: list[str], drops: dict[str, tuple[tuple[int, int], tuple[int, int]]]) -> None:
    player_host = read_records(folder / "player_host.jsonl")
    played = played_frames(graph.log("player"))
    seen = sum(r["k"] == "image" for r in player_host)
    sent = send_times(player_host, played, args.rate)
    voter_host = read_records(folder / "voter_host.jsonl")
    matches: dict[int, dict] = {}
    for r in voter_host:
        if r["k"] == "match":
            matches.setdefault(frame_index(r["s"]), r)
    ballots: dict[tuple[int, str], float] = {}
    for r in voter_host:
        if r["k"] == "ballot":
            ballots.setdefault((frame_index(r["s"]), r["n"]), r["t"])
    frames = sorted(sent)
    arrived = sum(1 for (f, _) in ballots if f in sent)
    stats = diagnostic_values(voter_host)
    counted = {key: sum(int(status_of(stats, BALLOTS_OF, t).get(key, 0)) for t in EIGHT)
               for key in ("received", "late")}
    decided = [f for f in frames if f in matches]
    e2e = [1e3 * (matches[f]["t"] - sent[f]) for f in decided]
    voter_latency = [1e3 * matches[f]["latency"] for f in decided]
    with_missing = [f for f in decided if matches[f]["missing"]]
    print(f"{len(EIGHT)} precomputed techniques on {len(EIGHT)} hosts, player and voter on their own, {args.rate:.0f} frames/s "
          f"for {args.duration:.0f} s, image_qos {args.image_qos} ({os.cpu_count()} cores)")
    print(f"links: tbf {args.rate_mbit:g} Mbit/s on the technique and voter links, "
          f"{f'{args.player_rate_mbit:g} Mbit/s' if args.player_rate_mbit else 'no limit'} on the player's; queue {args.queue_ms:g} ms")
    print("netem: " + (f"{' '.join(netem)} on every link end" if netem else
                       "available, not asked for" if netem_ok else f"not available in this kernel (tc: {netem_answer}): no delay or loss emulated"))
    print(f"outages: {len(outages)} x {args.outage_s:g} s, every {args.outage_every:g} s ({args.outage_targets})")
    print(f"frames sent                {played}   (timed on the player's host: {seen}, the others by the player's schedule)")
    print(f"frames decided             {len(decided)}   without a decision: {len(frames) - len(decided)}   "
          f"decided with missing voters: {len(with_missing)}")
    print(f"ballots expected           {len(EIGHT) * played}   received by the voter: {counted['received']}   "
          f"lost: {len(EIGHT) * played - counted['received']}   late (after their frame's decision): {counted['late']}   "
          f"seen on the voter's host by the monitor: {arrived}")
    print(f"latency image -> decision  p50 {percentile(e2e, 50):.1f} ms   p99 {percentile(e2e, 99):.1f} ms   "
          f"max {max(e2e, default=float('nan')):.1f} ms")
    print(f"voter decision_latency     p50 {percentile(voter_latency, 50):.1f} ms   p99 {percentile(voter_latency, 99):.1f} ms "
          "(first ballot -> publish)")
    around: set[int] = set()
    for down, up, host in outages:
        window = [f for f in frames if down - AROUND_S <= sent[f] <= up + AROUND_S]
        around.update(window)
        lost = [f for f in window if f not in matches]
        partial = [f for f in window if f in matches and matches[f]["missing"]]
        worst = max((1e3 * (matches[f]["t"] - sent[f]) for f in window if f in matches), default=None)
        print(f"outage of {host:<7} at {down - min(sent.values(), default=down):5.1f} s: {len(window)} frames around it, "
              f"{len(lost)} without a decision, {len(partial)} with missing voters, worst latency "
              + (f"{worst:.0f} ms" if worst is not None else "- (none decided)"))
    calm = [f for f in frames if f not in around]
    calm_e2e = [1e3 * (matches[f]["t"] - sent[f]) for f in calm if f in matches]
    print(f"away from outages: {len(calm)} frames, {sum(f not in matches for f in calm)} without a decision, "
          f"{sum(f in matches and bool(matches[f]['missing']) for f in calm)} with missing voters, "
          f"latency p50 {percentile(calm_e2e, 50):.1f} ms p99 {percentile(calm_e2e, 99):.1f} ms")
    print("packets sent / dropped by each link's qdiscs (towards the host | from the host): " + ", ".join(
        f"{host} {into[0]}/{into[1]} | {out[0]}/{out[1]}" for host, (into, out) in drops.items()))
    print(f"logs: {folder}")


if __name__ == "__main__":
    sys.exit(main())
