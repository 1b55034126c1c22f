"""``python -m quadftc_ros.bag info|recover|filter|dir``: inspect, repair and trim bags.

- ``info BAG``: topics, types, counts, QoS, whether the file is complete;
- ``recover BROKEN OUT``: rewrite a truncated bag (recorder killed) into a complete one;
- ``filter IN OUT [--exclude T ...] [--topics T ...]``: copy a subset of topics;
- ``dir BAG.mcap DIR``: a rosbag2 directory view (metadata.yaml + link) for readers that
  need one (rosbags' AnyReader).

A file that is not an MCAP bag (missing, empty, text, too short, MCAP magic and garbage) or
has no readable chunk: exit 2 and one line saying why. A partly readable bag (truncated, a
corrupt chunk) is read up to its last good chunk with a warning naming what was lost.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from quadftc_ros.bag.reader import BagReader, BagReadError, copy_bag, recover, rosbag2_directory
from quadftc_ros.bag.writer import BagWriterError


def _info(path: str) -> int:
    reader = BagReader(path).scan()
    if reader.loss:
        print(f'warning: {reader.file_path}: {reader.loss}', file=sys.stderr)
    print(f'file:      {reader.file_path}')
    print(f'complete:  {reader.complete}' + ('' if reader.complete else f' ({reader.error})'))
    print(f'chunks:    {reader.chunk_count}')
    total = sum(t.count for t in reader.topics.values())
    print(f'messages:  {total}')
    for topic, info in sorted(reader.topics.items()):
        qos = info.qos_profiles()
        spec = (f"{qos[0].get('reliability')}/{qos[0].get('durability')}" if qos else '-')
        print(f'  {topic:32s} {info.type_name:45s} {info.count:7d}  {spec}')
    return 0


def _filter(src: str, dst: str, topics: list[str], exclude: list[str], overwrite: bool) -> int:
    summary, why = copy_bag(src, dst, include=topics or None, exclude=exclude,
                            overwrite=overwrite)
    if why:
        print(f'warning: {src}: {why}', file=sys.stderr)
    print(json.dumps(summary.as_dict()))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = argparse.ArgumentParser(prog='python -m quadftc_ros.bag', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    sub.add_parser('info').add_argument('bag')
    rec = sub.add_parser('recover')
    rec.add_argument('bag')
    rec.add_argument('out')
    rec.add_argument('--overwrite', action='store_true')
    flt = sub.add_parser('filter')
    flt.add_argument('bag')
    flt.add_argument('out')
    flt.add_argument('--topics', nargs='*', default=[])
    flt.add_argument('--exclude', nargs='*', default=[])
    flt.add_argument('--overwrite', action='store_true')
    view = sub.add_parser('dir')
    view.add_argument('bag')
    view.add_argument('directory')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if args.command == 'info':
            return _info(args.bag)
        if args.command == 'recover':
            summary, why = recover(args.bag, args.out, overwrite=args.overwrite)
            print(f'read up to: {why or "the end (file was complete)"}')
            print(json.dumps(summary.as_dict()))
            return 0
        if args.command == 'filter':
            return _filter(args.bag, args.out, args.topics, args.exclude, args.overwrite)
        print(rosbag2_directory(args.bag, args.directory))
        return 0
    except (BagReadError, BagWriterError, OSError) as err:
        # One line, no traceback: not a bag, no readable chunk, an unwritable output.
        print(f'error: {err}'.splitlines()[0], file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
