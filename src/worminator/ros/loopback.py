"""Keep ROS traffic on this host: Fast DDS pinned to 127.0.0.1, ROS 1 bound to localhost.

Used by the test-suite and by ``worminator ros2 ... --loopback`` / ``ros1 ... --loopback``.
Nothing here imports a middleware.

ROS 2 (Fast DDS): :func:`ros2_loopback_env` points ``FASTDDS_DEFAULT_PROFILES_FILE`` at the
profile shipped beside this module (one UDPv4 transport allowed only on 127.0.0.1, no
built-in or shared-memory transports, unicast discovery to 127.0.0.1, no multicast) and sets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (rmw_fastrtps then adds no multicast peer either).
``ROS_DOMAIN_ID`` separates concurrent sessions on one host: :func:`reserve_domain_id` picks
an id whose discovery ports are free and holds a lock file on it.

ROS 1: :func:`ros1_loopback_env` sets ``ROS_HOSTNAME=localhost`` (rospy and rosmaster then
bind to 127.0.0.1 and refuse non-local peers) and ``ROS_MASTER_URI=http://localhost:PORT``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import random
import socket
import tempfile
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

# RTPS well-known ports (DDSI-RTPS 2.x, 9.6.1.1): PB + DG * domain + offsets.
_PORT_BASE = 7400
_DOMAIN_GAIN = 250
_PARTICIPANT_GAIN = 2
_OFFSET_METATRAFFIC_UNICAST = 10
#: Highest ROS_DOMAIN_ID whose ports all fit below 65536 with Fast DDS's defaults.
MAX_DOMAIN_ID = 232


def fastdds_profile_path() -> Path:
    """Path of the shipped Fast DDS loopback profile (``fastdds_loopback.xml``)."""
    return Path(str(resources.files("worminator.ros").joinpath("fastdds_loopback.xml")))


def ros2_loopback_env(domain_id: int) -> dict[str, str]:
    """Environment variables that keep a ROS 2 (Fast DDS) process on loopback."""
    if not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
    return {
        "FASTDDS_DEFAULT_PROFILES_FILE": str(fastdds_profile_path()),
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


def ros1_loopback_env(master_port: int) -> dict[str, str]:
    """Environment variables for a ROS 1 process that talks to a master on this host only."""
    return {
        "ROS_MASTER_URI": f"http://localhost:{master_port}",
        "ROS_HOSTNAME": "localhost",
    }


def _udp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return False
            raise
    return True


def domain_in_use(domain_id: int, participants: int = 4) -> bool:
    """Whether a DDS participant on this host already holds a unicast discovery port of
    ``domain_id`` (checks the first ``participants`` participant ids)."""
    base = _PORT_BASE + _DOMAIN_GAIN * domain_id + _OFFSET_METATRAFFIC_UNICAST
    return not all(_udp_port_free(base + _PARTICIPANT_GAIN * p) for p in range(participants))


@contextlib.contextmanager
def reserve_domain_id(low: int = 100, high: int = MAX_DOMAIN_ID) -> Iterator[int]:
    """Pick a ROS_DOMAIN_ID in ``[low, high]`` that no one on this host uses, and hold it.

    A lock file (``$TMPDIR/worminator-ros-domain-N.lock``, ``flock``-ed) keeps two
    concurrent reservations apart; a free discovery port check keeps away from
    domains that other ROS 2 processes already use.
    """
    candidates = list(range(low, high + 1))
    random.shuffle(candidates)
    lock_dir = Path(tempfile.gettempdir())
    for domain_id in candidates:
        path = lock_dir / f"worminator-ros-domain-{domain_id}.lock"
        fh = open(path, "a+")  # noqa: SIM115 - held for the life of the reservation
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        try:
            if domain_in_use(domain_id):
                continue
            yield domain_id
            return
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {low}..{high}")


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free now (for a rosmaster)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def apply_env(env: dict[str, str]) -> None:
    """Set ``env`` in this process's environment (before the middleware is imported)."""
    os.environ.update(env)
