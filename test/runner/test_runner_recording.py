"""The runner's verdict on the recording (runner/graph.recording_problem), without a graph."""

from __future__ import annotations

import json

from quadftc_ros.runner.graph import recording_problem

ERROR = {'reason': '/d/b.mcap: no space left on device (ENOSPC)', 'errno': 'ENOSPC',
         'messages_kept': 611, 'bytes_kept': 176046, 'closed_cleanly': False,
         'messages_lost': 40}


def test_a_summary_with_a_storage_error_gives_the_reason_and_what_was_kept(tmp_path):
    summary = tmp_path / 'recorder.summary.json'
    summary.write_text(json.dumps({'recording_error': ERROR, 'failed_at_s': 0.914}))
    assert recording_problem(summary, 0) == (
        '/d/b.mcap: no space left on device (ENOSPC); at 0.91 s sim time; kept 611 '
        'messages, 176046 B (not closed: readable to its last complete chunk)')


def test_a_clean_summary_and_exit_0_is_no_problem(tmp_path):
    summary = tmp_path / 'recorder.summary.json'
    summary.write_text(json.dumps({'recording_error': None, 'complete': True}))
    assert recording_problem(summary, 0) is None


def test_a_killed_recorder_without_summary_is_reported_with_its_exit_code(tmp_path):
    problem = recording_problem(tmp_path / 'missing.json', -9)
    assert problem.startswith('recorder exited with code -9 without closing the bag')


def test_the_closed_line_stands_in_for_a_summary_file_that_could_not_be_written(tmp_path):
    log = tmp_path / 'recorder.log'
    log.write_text('[INFO] recording to /d/b.mcap\n[recorder] closed '
                   + json.dumps({'recording_error': {**ERROR, 'closed_cleanly': True},
                                 'failed_at_s': 2.5}) + '\n')
    assert recording_problem(tmp_path / 'missing.json', 0, log) == (
        '/d/b.mcap: no space left on device (ENOSPC); at 2.50 s sim time; kept 611 '
        'messages, 176046 B')
