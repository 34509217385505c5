"""``bag_summary``: list a bag's topics, counts and duration; export its run to numpy.

Exit codes: 0 ok (also when the reader of the output stops early, as ``| head`` does), 2 the
bag cannot be read (the message says which file and why), 1 the ``--npz`` file cannot be
written.
"""

import argparse
import os
from pathlib import Path
import sys
from typing import Optional

import numpy as np

from mp_bringup.bag import summarize
from mp_bringup.run_data import load_run


def export_npz(bag: Path, path: Path) -> None:
    """Write a run's trajectories, detections and events to one ``.npz`` file."""
    run = load_run(bag)
    arrays = {f'pursuer_{i}': a for i, a in run.pursuers.items()}
    arrays.update({f'target_{i}': a for i, a in run.targets.items()})
    arrays['detections'] = run.detections
    arrays['tracks'] = run.tracks
    arrays['captures'] = np.array([(c.stamp, c.target_id, c.pursuer, c.x, c.y)
                                   for c in run.captures]).reshape(-1, 5)
    arrays['exits'] = np.array([(e.stamp, e.target_id, e.x, e.y)
                                for e in run.exits]).reshape(-1, 4)
    arrays['collisions'] = np.array(run.collisions).reshape(-1, 4)
    np.savez(path, **arrays)


def main(argv: Optional[list[str]] = None) -> int:
    """Print a bag's summary (and optionally export it)."""
    parser = argparse.ArgumentParser(prog='bag_summary', description=__doc__.split('\n')[0])
    parser.add_argument('bag', type=Path, help='bag folder (with metadata.yaml) or file')
    parser.add_argument('--npz', type=Path, default=None,
                        help='also write the run as numpy arrays to this .npz file: '
                        'pursuer_<i> (t, x, y, theta, v, w), target_<j> (t, x, y, vx, vy), '
                        'detections (t, sensor, x, y), tracks (t, id, x, y, vx, vy, '
                        'confirmed), captures, exits, collisions')
    args = parser.parse_args(argv)
    try:
        topics, start, end = summarize(args.bag)
    except Exception as exc:  # rosbags raises several unrelated types for unreadable bags
        print(f'bag_summary: error: {args.bag}: cannot be read as a rosbag2 bag: {exc}',
              file=sys.stderr)
        return 2
    lines = [f'bag: {args.bag}',
             f'duration: {end - start:.3f} s (from {start:.3f} to {end:.3f} s)',
             f'messages: {sum(t.count for t in topics)} on {len(topics)} topics']
    width = max((len(t.topic) for t in topics), default=5)
    lines += [f'  {t.topic:<{width}}  {t.count:>8}  {t.msgtype}' for t in topics]
    emit('\n'.join(lines))
    if args.npz is not None:
        try:
            export_npz(args.bag, args.npz)
        except OSError as exc:
            print(f'bag_summary: error: --npz {args.npz}: cannot be written: '
                  f'{exc.strerror or exc}', file=sys.stderr)
            return 1
        except Exception as exc:  # noqa: BLE001 (as above: a message that cannot be read)
            print(f'bag_summary: error: {args.bag}: its messages cannot be read: {exc}',
                  file=sys.stderr)
            return 2
        emit(f'wrote {args.npz}')
    return 0


def emit(text: str) -> None:
    """Print ``text``; once the reader has gone (``| head``), drop the rest quietly.

    As POSIX tools do, a closed pipe ends the output without a word; the work that does not
    go to stdout (the ``--npz`` file) is still done.
    """
    try:
        print(text, flush=True)
    except BrokenPipeError:
        # Whatever is still buffered, and every later print, goes nowhere (also at exit).
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


if __name__ == '__main__':
    sys.exit(main())
