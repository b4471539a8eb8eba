"""The MAVLink contract between the three processes: vehicle, autopilot, ground tools.

``sim serve`` (the simulated vehicle), ``autopilot serve`` (the flight
controller) and ``gcs`` (the ground tools) talk only through MAVLink over
UDP; what each may send, in which frame, unit and rate, is written here, one
module a topic, as PX4's ``msg/*.msg`` files write its uORB topics:

============================  ===============================================
:mod:`mavcontract.udp`        the MAVLink 2 endpoint on one UDP socket
:mod:`mavcontract.signing`    MAVLink 2 message signing: keys, checks
:mod:`mavcontract.hil`        vehicle <-> autopilot: HIL_SENSOR, HIL_GPS,
                              HIL_STATE_QUATERNION, HIL_ACTUATOR_CONTROLS,
                              BATTERY_STATUS
:mod:`mavcontract.geodesy`    local NED <-> geodetic about home
:mod:`mavcontract.modes`      PX4 custom-mode numbers
:mod:`mavcontract.streams`    our telemetry names (NAMED_VALUE_FLOAT,
                              DEBUG_VECT ``SUP``), law codes, event texts
:mod:`mavcontract.instances`  ports and system ids of SITL instance N
:mod:`mavcontract.presets`    the one home of every number (airframe, gains,
                              thresholds, sensor noise, battery, home) and
                              the ground-station parameters declared on it
                              (MAVLink name, type, range, description)
:mod:`mavcontract.energy`     the paper's rotor energy (Eq. 43)
:mod:`mavcontract.trajectory` the paper's named references (T1-T4, BRAKE...)
:mod:`mavcontract.process`    what every process's command line shares
============================  ===============================================

The presets, energy and named references are here because all three
processes must agree on them (the vehicle flies the airframe the autopilot
controls, starts on the reference it flies; the ground tools turn the
references into missions and compute the same energy), and one fact has one
home. Dependencies: the standard library, pymavlink, pymap3d and numpy (the
values on both sides are numpy vectors), plus click in ``process`` (the
shared command-line options); never ``autopilot``, ``sim`` or ``gcs``.
"""


def __getattr__(name: str) -> str:
    """``__version__``, read from the installed metadata when asked (importlib.metadata
    costs more than a whole ``gcs --help`` should)."""
    if name != "__version__":
        raise AttributeError(f"module 'mavcontract' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("dualswitch-autopilot")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree without install
        return "0.0.0"
