"""Progress as log lines (fipwc_cli/logs.py): a modest rate, the file-only flag, Hydra's console filter."""

import logging

from fipwc_cli.logs import ConsoleFilter, ProgressLog


def _lines(caplog):
    return [(r.getMessage(), getattr(r, "file_only", None)) for r in caplog.records]


def test_a_line_every_tenth_and_at_the_end_not_every_update(caplog):
    caplog.set_level(logging.INFO, logger="fipwc")
    clock = iter(range(0, 10_000)).__next__
    p = ProgressLog("pd / paper", 1000, "run-steps", to_console=False, clock=lambda: clock() * 0.001)
    for done in range(10, 1001, 10):
        p.update(done)
    msgs = [m for m, _ in _lines(caplog)]
    assert len(msgs) == 10 and msgs[-1] == "pd / paper: 1,000/1,000 run-steps (100%)"
    assert msgs[0].startswith("pd / paper: 100/1,000 run-steps (10%), about ")
    assert all(f is True for _, f in _lines(caplog))  # on a terminal the bar shows it: file only


def test_a_line_after_the_interval_even_between_marks(caplog):
    caplog.set_level(logging.INFO, logger="fipwc")
    now = [0.0]
    p = ProgressLog("training", 10_000, "decisions", to_console=True, interval=30.0, clock=lambda: now[0])
    p.update(1)
    now[0] = 31.0
    p.update(50)  # 0.5%, but 31 s without a line
    (msg, file_only), = _lines(caplog)
    assert msg.startswith("training: 50/10,000 decisions (0%)") and file_only is False


def test_a_resumed_start_is_not_reported_as_progress(caplog):
    caplog.set_level(logging.INFO, logger="fipwc")
    p = ProgressLog("study", 100, "run-steps", to_console=True, clock=lambda: 0.0)
    p.update(50)  # the chunks a resumed study already had
    assert _lines(caplog) == []
    p.update(52)  # not yet the next mark (60%)
    assert _lines(caplog) == []
    p.update(100)
    assert _lines(caplog)[-1][0] == "study: 100/100 run-steps (100%)"


def test_the_console_filter_drops_file_only_records():
    rec = logging.LogRecord("fipwc", logging.INFO, __file__, 1, "x", None, None)
    assert ConsoleFilter().filter(rec)
    rec.file_only = True
    assert not ConsoleFilter().filter(rec)
