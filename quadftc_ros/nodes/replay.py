"""Node `replay`: publishes a bag back over DDS with /clock at 1x, Nx or as fast as taken.

Frames (all messages of one sim instant, `bag.replay.load_plan`) are published in time
order. ``rate`` paces them against the wall clock (0 = no pacing). With ``pace_topic`` the
replay waits, after each frame holding a ``pace_inputs`` message, until the node under test
has answered that instant (a ``pace_topic`` message stamped at least the frame's time) or
``pace_timeout`` passes: "as fast as the subscribers take it", with nothing dropped.

Size: a little over ~150 lines: wall-clock pacing and the pace_topic handshake; the
schedule is bag/replay.py.
"""

from __future__ import annotations

import json
import sys
import time
from importlib import import_module

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from quadftc_ros.bag import BagReadError
from quadftc_ros.bag.qos import qos_from_profile_dict
from quadftc_ros.bag.replay import ReplayScheduler, load_plan, parse_remaps, stamp_ns
from quadftc_ros.nodes.common import ParamSpec, declare_parameters, run_node
from quadftc_ros.nodes.msgs import time_to_msg

PARAMS = (
    ParamSpec('bag', '', 'bag to replay (.mcap file or rosbag2 directory) [path]',
              read_only=True),
    ParamSpec('rate', 1.0, 'speed: 1 = real time, N = N x, 0 = as fast as possible [-]',
              minimum=0.0, maximum=1000.0, read_only=True),
    ParamSpec('topics', [''], 'recorded topics to replay; [""] = all', read_only=True),
    ParamSpec('exclude_topics', [''], 'recorded topics never replayed', read_only=True),
    ParamSpec('remap', [''], 'renames, each "/recorded:=/published"', read_only=True),
    ParamSpec('clock', 'auto', 'auto = the recorded /clock if selected, else generated',
              choices=('auto', 'recorded', 'generated', 'none'), read_only=True),
    ParamSpec('order', 'stamp', 'frame instants from message stamps or log times',
              choices=('stamp', 'log'), read_only=True),
    ParamSpec('pace_topic', '', 'wait for this topic to answer each frame; "" = off',
              read_only=True),
    ParamSpec('pace_inputs', ['/sim/imu'], 'frames holding these topics are waited on',
              read_only=True),
    ParamSpec('pace_timeout', 1.0, 'longest wait for the pace topic [s, wall]', minimum=0.001,
              maximum=60.0, read_only=True),
    ParamSpec('wait_for_topics', [''], 'start once each has a subscriber', read_only=True),
    ParamSpec('start_delay', 0.5, 'wait after subscribers appear (matching) [s, wall]',
              minimum=0.0, maximum=60.0, read_only=True),
    ParamSpec('queue_depth', 1000, 'publisher history depth [messages]', minimum=1,
              maximum=100000, read_only=True),
    ParamSpec('exit_when_done', True, 'exit after the last frame', read_only=True),
)


def _message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (ImportError when not installed)."""
    pkg, kind, name = type_name.split('/')
    return getattr(import_module(f'{pkg}.{kind}'), name)


class Replay(Node):
    """Publishes the frames of a bag on a wall-clock timer."""

    def __init__(self) -> None:
        super().__init__('replay')
        #: Result = exit code once the bag is played out (run_node stops spinning).
        self.done = Future()
        self._p = p = declare_parameters(self, PARAMS)
        if not p['bag'].strip():
            # Never a default: Path('') is the current folder, whose first .mcap would go
            # out on the live domain, /clock included (issue 20.4).
            raise ValueError("parameter 'bag' is required (no bag given): "
                             'ros2 run quadftc_ros replay --ros-args -p bag:=RUN.mcap')
        clean = [t for t in p['exclude_topics'] if t]
        try:
            plan = load_plan(p['bag'], include=[t for t in p['topics'] if t], exclude=clean,
                             remap=parse_remaps(p['remap']), order=p['order'])
        except BagReadError as err:  # its one line names the path and why
            raise ValueError(f'cannot replay: {err}') from err
        except (ValueError, OSError) as err:
            raise ValueError(f'cannot replay {p["bag"]!r}: {err}') from err
        if plan.loss:
            self.get_logger().warning(f'{p["bag"]}: {plan.loss}')
        clock = p['clock'] if p['clock'] != 'auto' else (
            'recorded' if plan.has_clock else 'generated')
        skip_recorded_clock = clock in ('generated', 'none')
        self._generate_clock = clock == 'generated'
        self._pubs = {}
        for topic, (type_name, qos) in plan.topics.items():
            if skip_recorded_clock and topic == '/clock':
                continue
            try:
                msg_class = _message_class(type_name)
            except (ImportError, AttributeError, ValueError):
                # No Python typesupport here (tf2_msgs/msg/TFMessage of /tf, /tf_static:
                # no wheel exists): that topic stays in the bag, for Foxglove and rosbags.
                self.get_logger().warning(f'not replaying {topic}: no typesupport for '
                                          f'{type_name} installed')
                continue
            # The recorded reliability and durability: a latched topic (/sim/episode,
            # /aela/mode) stays latched for the graph's transient-local readers, and a
            # volatile one does not hand a late joiner up to queue_depth old samples.
            profile = qos_from_profile_dict(qos[0] if qos else {}, p['queue_depth'])
            self._pubs[topic] = self.create_publisher(msg_class, topic, profile)
        if self._generate_clock:
            self._clock_pub = self.create_publisher(ClockMsg, '/clock', 10)
        self._scheduler = ReplayScheduler(
            plan.frames, rate=p['rate'], pace_timeout_s=p['pace_timeout'],
            pace_inputs=[t for t in p['pace_inputs'] if t] if p['pace_topic'] else ())
        self._pace_stamp = -1
        self._pace_sub = None
        self.published = 0
        self._started = False
        self._ready_at: float | None = None
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(0.0005, self._tick, clock=wall)
        self.get_logger().info(f'replaying {len(plan.frames)} frames, '
                               f'{plan.message_count} messages from {p["bag"]}')

    def _pace_ready(self) -> bool:
        topic = self._p['pace_topic']
        if not topic or self._pace_sub is not None:
            return True
        types = dict(self.get_topic_names_and_types()).get(topic)
        if not types:
            return False
        msg_class = _message_class(types[0])

        def _on_pace(data: bytes) -> None:
            stamp = stamp_ns(types[0], data)
            if stamp is not None:
                self._pace_stamp = max(self._pace_stamp, stamp)
        self._pace_sub = self.create_subscription(msg_class, topic, _on_pace, 100, raw=True)
        return False  # give the new subscription a start_delay to match

    def _ready(self, now: float) -> bool:
        if self._started:
            return True
        waiting_for = [t for t in self._p['wait_for_topics']
                       if t and self.count_subscribers(t) < 1]
        if waiting_for or not self._pace_ready():
            self._ready_at = None
            return False
        if self._ready_at is None:
            self._ready_at = now + self._p['start_delay']
        self._started = now >= self._ready_at
        return self._started

    def _tick(self) -> None:
        now = time.monotonic()
        if not self._ready(now):
            return
        for frame in self._scheduler.due_frames(now, self._pace_stamp):
            self._publish(frame)
        if self._scheduler.done:
            self._finish(now)

    def _publish(self, frame) -> None:
        if self._generate_clock:
            self._clock_pub.publish(ClockMsg(clock=time_to_msg(frame.time_ns * 1e-9)))
        for message in frame.messages:
            publisher = self._pubs.get(message.topic)
            if publisher is not None:
                publisher.publish(message.data)
                self.published += 1

    def _finish(self, now: float) -> None:
        # Exiting drops samples not yet delivered: wait for the readers' acknowledgements
        # (per-message waits would be far too slow: an ack rides on a DDS heartbeat).
        for publisher in self._pubs.values():
            publisher.wait_for_all_acked(Duration(seconds=5.0))
        report = {'published': self.published, **self._scheduler.report(now)}
        print(f'[replay] done {json.dumps(report)}', file=sys.stderr, flush=True)
        self._timer.cancel()
        if self._p['exit_when_done']:
            self.done.set_result(0)


def main(args: list[str] | None = None) -> int:
    """``ros2 run quadftc_ros replay``."""
    return run_node(Replay, args)


if __name__ == '__main__':
    sys.exit(main())
