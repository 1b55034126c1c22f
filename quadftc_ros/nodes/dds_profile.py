"""DDS set-up of a process before ``rclpy.init``: Fast DDS on loopback, security that fails closed.

Two policies, applied to an environment mapping (``os.environ`` in a node, the runner, the
test fixture; a child's environment in the runner):

* **Loopback transports.** ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` only restricts
  *discovery*: Fast DDS 2.14 (Jazzy's ``rmw_fastrtps_cpp``) still binds its UDP sockets on
  0.0.0.0 and opens a sender on every non-loopback interface. When discovery is
  loopback-only and the user has no Fast DDS profile of their own, the package's
  ``config/dds/loopback.xml`` is applied instead: shared memory plus UDPv4 on 127.0.0.1
  only, discovery by unicast to 127.0.0.1. The range is then handed to the middleware
  (``SYSTEM_DEFAULT``) because the rmw's own LOCALHOST handling adds a 0.0.0.0 unicast
  locator on top of any profile, which brings the 0.0.0.0 and non-loopback sockets back.
* **Security fails closed.** With ``ROS_SECURITY_ENABLE=true`` rcl's default strategy is
  Permissive: a node whose keys are missing runs *without* security and says little. Here
  the strategy is Enforce, a Permissive one or a malformed switch is refused, each process
  gets its own enclave (``/quadftc_ros/<executable>``), and any start-up error of rcl or
  the rmw while security is requested (no keystore, no enclave, a Fast DDS built without
  the security plugins, as the pip wheel is) ends the process with one line and exit code
  ``SECURITY_REFUSED_EXIT_CODE``. Nothing is guessed: the real rcl/rmw start-up is the
  test, so a ROS install with SROS2 and a complete keystore starts normally.

No rclpy import at module level: the runner's environment code uses the pure functions.
See docs/security.md.

Size: not a node but the DDS set-up every process shares (nodes, the runner, the tests):
the loopback profile and the security policy, one section each.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
from collections.abc import MutableMapping, Sequence
from pathlib import Path

__all__ = ['PROFILE_VARIABLE', 'PROFILE_VARIABLES', 'SWITCH_VARIABLE',
           'SECURITY_REFUSED_EXIT_CODE', 'ENCLAVE_PREFIX', 'RUNNER_ENCLAVE',
           'loopback_profile_path', 'loopback_only', 'apply_loopback_profile',
           'security_requested', 'security_refusal', 'prepare_security', 'enclave_for',
           'security_failure', 'prepare_process', 'process_label', 'StartupStderr',
           'init_rclpy', 'try_security', 'prepare_command']

#: What Fast DDS 2.x reads (Jazzy's rmw_fastrtps_cpp links Fast DDS 2.14).
PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: Fast DDS 3 reads the second name; a user who sets either one has a profile of their own.
PROFILE_VARIABLES = (PROFILE_VARIABLE, 'FASTDDS_DEFAULT_PROFILES_FILE')
#: ``off`` leaves Fast DDS's built-in transports in place (measurements, debugging).
SWITCH_VARIABLE = 'QUADFTC_DDS_PROFILE'
#: EX_CONFIG (sysexits.h): security was requested and cannot be had.
SECURITY_REFUSED_EXIT_CODE = 78
#: Enclaves of this package's processes live under this prefix in the keystore.
ENCLAVE_PREFIX = '/quadftc_ros'
#: The runner's own node (quadftc run); never handed on to the nodes it starts.
RUNNER_ENCLAVE = f'{ENCLAVE_PREFIX}/runner'

_PROFILE_RELATIVE = Path('dds') / 'loopback.xml'


def loopback_profile_path() -> Path:
    """The shipped ``config/dds/loopback.xml``: installed share/ first, else the source tree.

    Raises:
        FileNotFoundError: neither has it (a broken install).

    """
    from quadftc_ros.core.airframe import default_config_dir

    source_tree = Path(__file__).resolve().parents[2] / 'config'
    for base in (default_config_dir(), source_tree):
        path = base / _PROFILE_RELATIVE
        if path.is_file():
            return path
    raise FileNotFoundError(f'{_PROFILE_RELATIVE} is in neither {default_config_dir()} nor '
                            f'{source_tree}: reinstall the package')


def loopback_only(env: MutableMapping[str, str]) -> bool:
    """Whether ``env`` asks rcl for loopback-only discovery and names no static peer.

    Exactly rcl's reading: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, or the deprecated
    ``ROS_LOCALHOST_ONLY=1`` (which rcl still honours over the range). Static peers
    (``ROS_STATIC_PEERS``) may be other hosts, so a graph with them keeps the network.
    """
    localhost = (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') == 'LOCALHOST'
                 or env.get('ROS_LOCALHOST_ONLY', '') == '1')
    return localhost and not env.get('ROS_STATIC_PEERS', '').strip()


def apply_loopback_profile(env: MutableMapping[str, str]) -> bool:
    """Bind Fast DDS to 127.0.0.1 in ``env`` when discovery is loopback-only; True if applied.

    Leaves ``env`` unchanged when the user set a profiles file, asked for a wider range
    (SUBNET, static peers: they get the normal transports) or set
    ``QUADFTC_DDS_PROFILE=off``. Idempotent: an environment this function already changed
    is left alone. Must run before the process creates its first DDS participant (Fast DDS
    reads the file once per process).
    """
    if (any(name in env for name in PROFILE_VARIABLES) or not loopback_only(env)
            or env.get(SWITCH_VARIABLE) == 'off'):
        return False
    env[PROFILE_VARIABLE] = str(loopback_profile_path())
    # The profile does the confining; rmw_fastrtps' LOCALHOST branch would add a 0.0.0.0
    # metatraffic locator on top of it (and 0.0.0.0 + eth0 sender sockets with it).
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    env.pop('ROS_LOCALHOST_ONLY', None)  # rcl would turn it back into LOCALHOST
    return True


def security_requested(env: MutableMapping[str, str]) -> bool:
    """Whether ``env`` mentions ROS_SECURITY_ENABLE with anything but empty or 'false'."""
    return env.get('ROS_SECURITY_ENABLE', '').strip() not in ('', 'false')


def security_refusal(env: MutableMapping[str, str]) -> str | None:
    """Why security, as ``env`` requests it, cannot be relied on; None if it may be tried.

    Checked before rcl sees the variables, because rcl silently runs insecure on both: it
    enables security only for exactly ``true``, and its Permissive strategy starts a node
    without its keys.
    """
    if not security_requested(env):
        return None
    enable = env['ROS_SECURITY_ENABLE']
    if enable != 'true':
        return (f"ROS_SECURITY_ENABLE={enable!r} is neither 'true' nor 'false' (rcl would "
                'start without security)')
    strategy = env.get('ROS_SECURITY_STRATEGY', '')
    if strategy not in ('', 'Enforce'):
        return (f"ROS_SECURITY_STRATEGY={strategy!r} would let a process without its keys "
                "start insecure: use 'Enforce' (or leave it unset)")
    if not env.get('ROS_SECURITY_KEYSTORE', '').strip():
        return 'ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set (no keystore)'
    return None


def prepare_security(env: MutableMapping[str, str]) -> None:
    """Make rcl enforce security when it is requested (Enforce instead of Permissive)."""
    if security_requested(env) and not env.get('ROS_SECURITY_STRATEGY'):
        env['ROS_SECURITY_STRATEGY'] = 'Enforce'


def process_label(args: Sequence[str] | None = None) -> str:
    """The executable's name (``sim``, ``container``) from argv[0], as an enclave-safe word."""
    argv = list(sys.argv if args is None else args)
    stem = Path(argv[0]).stem if argv else ''
    return re.sub(r'[^A-Za-z0-9_]', '_', stem) or 'quadftc'


def enclave_for(label: str) -> str:
    """The SROS2 enclave of one process of this package: ``/quadftc_ros/<label>``."""
    return f'{ENCLAVE_PREFIX}/{label}'


def _with_enclave(args: Sequence[str] | None, label: str,
                  env: MutableMapping[str, str]) -> list[str] | None:
    """``args`` plus ``--ros-args --enclave /quadftc_ros/<label>`` unless one is chosen."""
    if not security_requested(env) or env.get('ROS_SECURITY_ENCLAVE_OVERRIDE'):
        return None if args is None else list(args)
    argv = list(sys.argv if args is None else args)
    if '--enclave' in argv or '-e' in argv:
        return argv
    return [*argv, '--ros-args', '--enclave', enclave_for(label)]


def prepare_process(args: Sequence[str] | None = None,
                    env: MutableMapping[str, str] | None = None
                    ) -> tuple[list[str] | None, str | None]:
    """Everything a process does to its environment before ``rclpy.init``.

    Applies the loopback profile and the security policy to ``env`` (default
    ``os.environ``: rcl and Fast DDS read the process environment).

    Returns:
        (the arguments for ``rclpy.init``, with the process's enclave when security is on;
        a one-line refusal if the process must not start, else None).

    """
    env = os.environ if env is None else env
    apply_loopback_profile(env)
    refusal = security_refusal(env)
    if refusal is not None:
        return None if args is None else list(args), refusal
    prepare_security(env)
    return _with_enclave(args, process_label(args), env), None


def security_failure(error: BaseException, args: Sequence[str] | None = None,
                     env: MutableMapping[str, str] | None = None) -> str | None:
    """One line for an rcl/rmw start-up error while security is requested, else None.

    ``args`` are those given to ``rclpy.init`` (they name the enclave). rcl's and the rmw's
    messages carry source locations and a second line of build advice; the first clause is
    the reason (e.g. "This Fast DDS version doesn't have the security libraries",
    "SECURITY ERROR: directory '<keystore>/enclaves' does not exist.").
    """
    env = os.environ if env is None else env
    if not security_requested(env):
        return None
    lines = str(error).strip().splitlines()
    text = re.sub(r', at /\S+:\d+', '', lines[0]).strip() if lines else type(error).__name__
    argv = list(args or [])
    enclave = env.get('ROS_SECURITY_ENCLAVE_OVERRIDE', '')
    for flag in ('--enclave', '-e'):
        if not enclave and flag in argv[:-1]:
            enclave = argv[argv.index(flag) + 1]
    return (f'ROS_SECURITY_ENABLE=true but DDS security cannot be enforced: {text} '
            f"(keystore {env.get('ROS_SECURITY_KEYSTORE', '')!r}, enclave {enclave or '/'!r})")


class StartupStderr:
    """What rcl, Fast DDS and Python write to stderr (fd 2) while a secure start-up is tried.

    A failed secure start-up otherwise adds rcl's INFO "Found security directory" and an
    rclpy RuntimeWarning to the one line that explains it. Held in a temporary file; shown
    unchanged if the start-up works (``release()``), dropped when it is refused
    (``release(show=False)``). Inactive (nothing held) when ``active`` is false.
    """

    def __init__(self, active: bool) -> None:
        self._saved: int | None = None
        if not active:
            return
        sys.stderr.flush()
        self._file = tempfile.TemporaryFile()
        self._saved = os.dup(2)
        os.dup2(self._file.fileno(), 2)

    def release(self, show: bool = True) -> None:
        """Give fd 2 back (once; later calls do nothing) and show what was held if ``show``."""
        if self._saved is None:
            return
        sys.stderr.flush()
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._saved = None
        if show:
            self._file.seek(0)
            sys.stderr.buffer.write(self._file.read())
            sys.stderr.flush()
        self._file.close()


def init_rclpy(args: Sequence[str] | None = None
               ) -> tuple[list[str] | None, str | None, StartupStderr]:
    """``prepare_process`` then ``rclpy.init``: a node process's start-up, up to its nodes.

    Returns:
        (the arguments rclpy was given; the one-line refusal if the process must not
        start, rclpy then not initialised; the stderr held while a secure start-up is
        under way, to ``release()`` once the first node, the DDS participant, exists, or
        ``release(show=False)`` when it failed).

    """
    import rclpy
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.signals import SignalHandlerOptions

    args, refusal = prepare_process(args)
    held = StartupStderr(refusal is None and security_requested(os.environ))
    if refusal is None:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except rclpy_implementation.RCLError as error:
            refusal = security_failure(error, args)
            held.release(show=refusal is None)
            if refusal is None:
                raise
    return args, refusal, held


def try_security(args: Sequence[str] | None = None) -> str | None:
    """Start rcl and one DDS participant as the process will; the refusal line, or None.

    For a command (the runner) that must refuse before it starts anything: the real rcl and
    rmw start-up with the process's variables is the only honest test of whether security
    can be enforced here. A throwaway context, shut down again; only called when security
    is requested.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    held = StartupStderr(True)
    try:
        rclpy.init(args=list(args or []), context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = Node('quadftc_security_check', context=context, enable_rosout=False,
                    start_parameter_services=False)
        node.destroy_node()
    except rclpy_implementation.RCLError as error:
        held.release(show=False)
        return security_failure(error, args) or str(error).splitlines()[0]
    finally:
        rclpy.try_shutdown(context=context)
        held.release()
    return None


def prepare_command(enclave: str, env: MutableMapping[str, str] | None = None) -> str | None:
    """A ``quadftc`` command's own DDS set-up, and its refusal line if it must not go on.

    Loopback discovery by default (the project's), the loopback profile, and with security
    requested: Enforce, ``enclave`` for the command's own node (``ROS_SECURITY_ENCLAVE_OVERRIDE``
    unless the user chose one) and a trial start-up (``try_security``).
    """
    env = os.environ if env is None else env
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    apply_loopback_profile(env)
    refusal = security_refusal(env)
    if refusal is not None or not security_requested(env):
        return refusal
    prepare_security(env)
    env.setdefault('ROS_SECURITY_ENCLAVE_OVERRIDE', enclave)
    return try_security()
