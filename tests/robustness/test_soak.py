"""Every port of one server at once (``tools/soak.py --all-ports``): a few seconds in
the default suite, a minute behind ``-m slow``."""

from __future__ import annotations

from pathlib import Path

import pytest
from tools.soak_ports import all_ports

#: a log limit the short run passes part way through (about 1500 rows)
SHORT_LOG_LIMIT_KIB = 48


def _check(figures: dict) -> None:
    assert figures["crashes"] == 0, figures
    assert figures["exit_code"] == 0, figures
    assert figures["answering_at_end"]["host"], figures
    assert figures["answering_at_end"]["control"], figures
    assert figures["fds"]["end"] == figures["fds"]["start"], figures
    assert figures["rss_kib"]["end"] - figures["rss_kib"]["start"] < 8 * 1024, figures
    for name, run in figures["ports"].items():
        assert run["lines"] > 0 and run["reconnects"] > 0, (name, figures)
        assert not run["failures"], (name, figures)
    assert figures["ports"]["host"]["mismatches"] == 0, figures
    log = figures["log"]
    assert log["valid_csv"] and log["written_matches_file"], figures
    assert log["lost"] == 0, figures


@pytest.fixture(scope="module")
def short_soak(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return all_ports(3.0, Path(tmp_path_factory.mktemp("soak")), log_limit_kib=SHORT_LOG_LIMIT_KIB)


def test_all_ports_at_once_for_a_few_seconds(short_soak) -> None:
    _check(short_soak)
    # The log met its limit: stopped once, announced, every later row counted.
    assert short_soak["log"]["failure_announced"] == 1, short_soak
    assert short_soak["log"]["not_written_after_failure"] > 0, short_soak


def test_the_slcan_port_answers_after_the_soak(short_soak) -> None:
    assert short_soak["answering_at_end"]["slcan"], short_soak


@pytest.mark.slow
def test_all_ports_at_once_for_a_minute(tmp_path) -> None:
    figures = all_ports(60.0, tmp_path)
    _check(figures)
    assert figures["answering_at_end"]["slcan"], figures
