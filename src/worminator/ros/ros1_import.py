"""Import ROS 1 (rospy) from Debian's packages into any CPython 3.11.

Debian ships ROS 1 for its own ``/usr/bin/python3`` (3.11 on bookworm) in
``/usr/lib/python3/dist-packages``. Worminator usually runs in another interpreter (pyenv,
a venv) that also holds the ROS 2 wheels, and ROS 2 and ROS 1 use the same names for
their message packages (``sensor_msgs``, ``geometry_msgs``, ``std_msgs``, ``nav_msgs``,
``rosgraph_msgs``...). Putting Debian's directory on ``sys.path`` would either shadow this
interpreter's packages (in front) or lose to the ROS 2 message packages (behind).

:func:`enable_ros1` instead installs two import finders, and touches ``sys.path`` not at all:

* in front of all others, one that resolves *ROS 1 packages only* from the ROS 1 directory:
  the client libraries (rospy, rosgraph, roslib, genpy, ...) and every package there that
  has a ``msg/`` or ``srv/`` subpackage (the generated message packages);
* behind all others, one that resolves anything still not found (netifaces, rospkg,
  catkin_pkg, defusedxml...) from the ROS 1 directory.

It is called only by the ROS 1 nodes, so nothing else in the process is affected. A
process can hold ROS 1 or ROS 2 message packages, not both: ROS 1 nodes run in their own
process (``worminator ros1 ...``).

The ROS 1 directory is, in order: ``$WORMINATOR_ROS1_PYTHONPATH`` (``:``-separated), the
directory where ``rospy`` is already importable from (a Noetic install on ``PYTHONPATH``),
``/usr/lib/python3/dist-packages``.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path

from worminator.ros.common import MiddlewareUnavailable

DEBIAN_DIST_PACKAGES = "/usr/lib/python3/dist-packages"

#: ROS 1 client libraries and tools (not message packages) that must come from ROS 1.
ROS1_LIBRARIES = frozenset(
    {
        "rospy",
        "rosgraph",
        "roslib",
        "rosmaster",
        "rostopic",
        "rosbag",
        "roslz4",
        "genpy",
        "genmsg",
        "rospkg",
        "catkin_pkg",
        "catkin",
        "roscpp",
        "rosnode",
        "rosparam",
        "rosservice",
        "roslaunch",
        "tf2_ros",
        "tf",
    }
)

_installed: _Ros1Finder | None = None


def _is_ros1_message_package(directory: Path, name: str) -> bool:
    pkg = directory / name
    return (pkg / "__init__.py").is_file() and ((pkg / "msg").is_dir() or (pkg / "srv").is_dir())


class _Ros1Finder(importlib.abc.MetaPathFinder):
    """Resolve top-level ROS 1 packages (``front``) or leftovers (``fallback``) from ``dirs``."""

    def __init__(self, dirs: list[str], *, front: bool) -> None:
        self.dirs = dirs
        self.front = front
        self._ros1_names: dict[str, bool] = {}

    def is_ros1_package(self, name: str) -> bool:
        cached = self._ros1_names.get(name)
        if cached is None:
            cached = name in ROS1_LIBRARIES or any(
                _is_ros1_message_package(Path(d), name) for d in self.dirs
            )
            self._ros1_names[name] = cached
        return cached

    def find_spec(self, fullname, path=None, target=None):  # noqa: D401 - importlib API
        if "." in fullname:
            return None  # submodules follow their package's __path__
        if self.front and not self.is_ros1_package(fullname):
            return None
        return importlib.machinery.PathFinder.find_spec(fullname, self.dirs)


def ros1_dirs() -> list[str]:
    """Directories that hold the ROS 1 Python packages, as :func:`enable_ros1` uses them."""
    override = os.environ.get("WORMINATOR_ROS1_PYTHONPATH")
    if override:
        return [d for d in override.split(os.pathsep) if d]
    if _installed is None:
        spec = importlib.util.find_spec("rospy")
        if spec is not None and spec.origin:
            return [str(Path(spec.origin).resolve().parent.parent)]
    return [DEBIAN_DIST_PACKAGES]


def enable_ros1() -> list[str]:
    """Make ``import rospy`` and the ROS 1 message packages work in this process.

    Idempotent. Returns the ROS 1 directories. Raises :class:`MiddlewareUnavailable` when
    ROS 1 is not installed, when this Python cannot load it, or when this process already
    imported a ROS 2 package of the same name.
    """
    global _installed
    if _installed is not None:
        return _installed.dirs
    dirs = ros1_dirs()
    if not any((Path(d) / "rospy" / "__init__.py").is_file() for d in dirs):
        raise MiddlewareUnavailable(
            f"ROS 1 (rospy) not found in {os.pathsep.join(dirs)}; install it with "
            "`bash scripts/install-system-deps.sh` (Debian: python3-rospy python3-rosmaster "
            "python3-rostopic python3-sensor-msgs python3-geometry-msgs python3-nav-msgs "
            "python3-std-msgs python3-netifaces) or set WORMINATOR_ROS1_PYTHONPATH"
        )
    front = _Ros1Finder(dirs, front=True)
    clashes = []
    for name, module in list(sys.modules.items()):
        if "." in name or not front.is_ros1_package(name):
            continue
        origin = getattr(module, "__file__", None) or ""
        if origin and not any(origin.startswith(d.rstrip("/") + "/") for d in dirs):
            clashes.append(f"{name} ({origin})")
    if clashes:
        raise MiddlewareUnavailable(
            "this process already imported non-ROS-1 packages with ROS 1 names: "
            + ", ".join(clashes)
            + "; run ROS 1 nodes in a process of their own (worminator ros1 ...)"
        )
    sys.meta_path.insert(0, front)
    sys.meta_path.append(_Ros1Finder(dirs, front=False))
    _installed = front
    importlib.invalidate_caches()
    return dirs


def import_rospy():
    """``enable_ros1()`` then ``import rospy``, with a one-line error if that fails."""
    dirs = enable_ros1()
    try:
        import rospy
    except ImportError as exc:
        raise MiddlewareUnavailable(
            f"cannot import ROS 1 from {os.pathsep.join(dirs)} with Python "
            f"{sys.version_info.major}.{sys.version_info.minor}: {exc} (Debian bookworm's "
            "ROS 1 needs CPython 3.11 and python3-netifaces)"
        ) from exc
    return rospy
