"""``quadftc calibrate-fdi``: arguments, the table file and the printout (the shell).

The measurement itself is core/fdi_calibration.py (``calibrate``, ``write_table``); this
module only parses the command line, calls it and prints the table next to the paper's.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from quadftc_ros.core import fdi_calibration
from quadftc_ros.core.fdi_calibration import PAPER_TABLE2_DPS, calibrate, write_table

__all__ = ['main']

#: The source tree's config/fdi_table.yaml, the default output.
SOURCE_TABLE = Path(__file__).resolve().parents[2] / 'config' / 'fdi_table.yaml'


def main(argv: Sequence[str] | None = None) -> int:
    """``quadftc calibrate-fdi [--output PATH] [--seeds N] [--losses ...]``."""
    # The core module's docstring is the help text, as it was when main lived there.
    parser = argparse.ArgumentParser(prog='quadftc calibrate-fdi',
                                     description=fdi_calibration.__doc__)
    parser.add_argument('--output', type=Path, default=SOURCE_TABLE,
                        help='YAML to write (default: the source tree\'s config/fdi_table.yaml)')
    parser.add_argument('--seeds', type=int, default=64, help='noise seeds per cell (>= 1)')
    parser.add_argument('--losses', type=float, nargs='+', default=[0.1, 0.2, 0.3, 0.4, 0.5],
                        help='losses to inject, each in (0, 1]')
    parser.add_argument('--config-dir', type=Path, default=None,
                        help='directory with ekf.yaml, fdi.yaml, airframe.yaml')
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.seeds < 1 or not all(0.0 < f <= 1.0 for f in args.losses):
        parser.error('--seeds must be >= 1 and every loss in (0, 1]')
    table = calibrate(args.losses, args.seeds, args.config_dir)
    write_table(table, args.output)
    print(f'{"loss":>6} ' + ' '.join(f'{m:>9}' for m in table['motors']) + '    paper')
    for loss in table['motors']['motor_1']['jumps']:
        row = [table['motors'][m]['jumps'][loss]['jump_dps'] for m in table['motors']]
        paper = PAPER_TABLE2_DPS.get(round(float(loss), 2), math.nan)
        print(f'{float(loss):6.2f} ' + ' '.join(f'{v:9.3f}' for v in row) + f'  {paper:7.2f}')
    print(f'max relative difference to the paper: {table["max_rel_err_vs_paper"]:.4f}')
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
