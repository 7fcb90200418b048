"""results.ResultSink: streamed CSV, and the tail of a run that stops early (read back, not kept)."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from scara_cosim.cosim import classify, results
from scara_cosim.system import scenario
from scara_cosim.system.arm import COLUMNS
from scara_cosim.system.from_scenario import from_scenario


def _arm(stop_time: float):
    """Our arm's system (thesis-fig13, its result table's columns) with ``stop_time`` [s]."""
    system = from_scenario(scenario.load(None, [f"experiment.stop_time={stop_time!r}"]))
    assert ("time",) + tuple(c.name for c in system.columns) == COLUMNS
    return system


def _rows(n_rows: int, blow_up_at: int, h: float = 0.01) -> np.ndarray:
    """Synthetic rows: s and e oscillate and grow; from row ``blow_up_at`` on q is past the bound."""
    rng = np.random.default_rng(7)
    i = np.arange(n_rows)
    data = np.zeros((n_rows, len(COLUMNS)))
    cols = {n: k for k, n in enumerate(COLUMNS)}
    data[:, cols["time"]] = i * h
    data[:, cols["q1"]] = np.where(i < blow_up_at, 0.01 * i, classify.Q_BOUND * 2)
    data[:, cols["q2"]] = np.sin(i * h)
    data[:, cols["s1"]] = (1 + i) * 1e-3 * np.sin(3 * i) + rng.normal(size=n_rows) * 1e-4
    data[:, cols["s2"]] = -0.5 * data[:, cols["s1"]]
    data[:, cols["e1"]] = 1e-4 * i
    data[:, cols["e2"]] = -2e-4 * i * np.cos(i)
    data[100, [cols["s1"], cols["e2"]]] = 10.0      # early peaks that the tail must not see
    return data


def _feed(sink, data: np.ndarray) -> int:
    """Feed rows to the sink as the master does (one ctypes row, reused); returns how many it took."""
    y = (ctypes.c_double * (len(COLUMNS) - 1))()
    for n, row in enumerate(data):
        y[:] = list(row[1:])
        if not sink(float(row[0]), y):
            return n + 1
    return len(data)


@pytest.mark.parametrize("with_file", [True, False])
def test_tail_of_an_early_stop_equals_the_tail_of_what_ran(tmp_path, with_file):
    data = _rows(5000, blow_up_at=3001)
    sink = results.ResultSink(tmp_path if with_file else None, _arm(100.0), chunk=64)
    rows = _feed(sink, data)
    assert rows == 3002 and sink.t_diverged == pytest.approx(30.01)
    sink.finish(complete=True)
    sink.tail_of_early_stop()
    # independent: the rows as fed, tail = the last 20 % of the time that ran
    ran = data[:rows]
    t = ran[:, 0]
    tail = t >= 0.8 * t[-1]
    cols = {n: i for i, n in enumerate(COLUMNS)}
    want_e = np.abs(ran[tail][:, [cols["e1"], cols["e2"]]]).max()
    want_s = np.abs(ran[tail][:, [cols["s1"], cols["s2"]]]).max()
    assert sink.judge.stats.max_e == want_e
    assert sink.judge.stats.max_s == want_s
    # and not the maxima over the whole run (the tail really was cut)
    assert want_s < np.abs(ran[:, [cols["s1"], cols["s2"]]]).max() == 10.0
    assert want_e < np.abs(ran[:, [cols["e1"], cols["e2"]]]).max() == 10.0
    if with_file:
        back = results.read_result(tmp_path)
        assert len(back["time"]) == 3002
        assert np.array_equal(back["time"], t)


def test_memory_of_a_streamed_run_does_not_keep_rows(tmp_path):
    sink = results.ResultSink(tmp_path, _arm(1000.0), chunk=64)
    _feed(sink, _rows(4000, blow_up_at=10**9))
    assert sink._history_rows == 0            # with a CSV nothing is kept in memory
    sink.finish(complete=True)
    assert (tmp_path / results.RESULT).is_file()


def test_memory_of_a_run_without_a_folder_keeps_only_the_last_rows(monkeypatch):
    """No CSV (sweeps): the sink keeps the last HISTORY_ROWS rows (whole chunks: fewer than HISTORY_ROWS
    + one chunk) for the tail of an early stop, and drops the older ones."""
    monkeypatch.setattr(results, "HISTORY_ROWS", 256)
    data = _rows(4000, blow_up_at=10**9)
    sink = results.ResultSink(None, _arm(1000.0), chunk=64)
    assert _feed(sink, data) == 4000
    sink.finish(complete=True)
    kept = np.concatenate(list(sink._history))
    assert 256 <= sink._history_rows == len(kept) < 256 + 64
    assert np.array_equal(kept, data[-len(kept):])             # the last rows, as fed


# -- the CSV text: every double read back exactly ------------------------------------------------
def test_csv_rows_read_back_to_the_same_doubles(tmp_path):
    """Random doubles over the whole range, and the awkward ones (-0.0, the smallest denormal, the
    largest double, values whose shortest decimal has 17 digits), and rows with nan / inf (those
    rows are written as np.savetxt writes them): np.loadtxt gives back every bit."""
    import io

    from scara_cosim.cosim import csvchunk
    rng = np.random.default_rng(3)
    n = 3 * csvchunk.PIECE + 5                      # several pieces and a short last one
    data = rng.standard_normal((n, len(COLUMNS))) * 10.0 ** rng.integers(-300, 300, (n, len(COLUMNS)))
    data[0, :6] = [-0.0, 5e-324, 1.7976931348623157e308, 0.1 + 0.2, 1 / 3, 2.0 ** 53 + 2]
    data[7, 3], data[8, 4], data[9, 5] = np.nan, np.inf, -np.inf
    fh = io.BytesIO()
    csvchunk.write_rows(fh, data)
    text = fh.getvalue()
    assert text.count(b"\n") == n and text == csvchunk.format_rows(data)
    back = np.loadtxt(io.BytesIO(text), delimiter=",")
    assert back.shape == data.shape
    same = (back.view(np.uint64) == data.view(np.uint64)) | (np.isnan(back) & np.isnan(data))
    assert same.all()
    lines = text.split(b"\n")
    assert lines[7].split(b",")[3] == b"nan" and lines[8].split(b",")[4] == b"inf"
    assert lines[0].split(b",")[0] == b"-0.0"
