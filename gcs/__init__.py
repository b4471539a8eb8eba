"""The ground-station side: CLI, SITL launcher, mission files, MAVLink client.

pymavlink picks its MAVLink version when first imported: the ground tools
speak MAVLink 2, so say so before any module of this package imports it.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
