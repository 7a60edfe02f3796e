"""The library's log records on the command line's stderr (gsfmu.cli.output.stderr_logging):
notes as they are, as many as -q/-v ask for, warnings always and prefixed with the command."""
import logging

import pytest

from gsfmu.cli.output import note, stderr_logging


def _say_everything():
    log = logging.getLogger("gsfmu.campaign.engine")
    log.warning("workers with 4 threads run one co-simulation at a time")
    logging.getLogger("gsfmu.cosim.artifacts").info("building the FMUs into fmus")
    logging.getLogger("gsfmu.cosim.artifacts").debug("using the gain table fmus/gain_table.json")
    note("campaign c: 8 runs", 0)
    note("which files", 1)


@pytest.mark.parametrize("verbosity,lines", [
    (-1, ["gsfmu campaign: warning: workers with 4 threads run one co-simulation at a time"]),
    (0, ["gsfmu campaign: warning: workers with 4 threads run one co-simulation at a time",
         "building the FMUs into fmus", "campaign c: 8 runs"]),
    (1, ["gsfmu campaign: warning: workers with 4 threads run one co-simulation at a time",
         "building the FMUs into fmus", "using the gain table fmus/gain_table.json", "campaign c: 8 runs",
         "which files"]),
])
def test_records_are_lines_on_stderr_as_verbose_as_asked(verbosity, lines, capsys):
    with stderr_logging("gsfmu campaign", verbosity):
        _say_everything()
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines() == lines


def test_the_logger_is_as_it_was_afterwards(capsys):
    logger = logging.getLogger("gsfmu")
    before = (logger.level, logger.propagate, list(logger.handlers))
    with pytest.raises(RuntimeError):
        with stderr_logging("gsfmu run", 1):
            raise RuntimeError
    assert (logger.level, logger.propagate, list(logger.handlers)) == before
    logging.getLogger("gsfmu.cosim.artifacts").info("not on stderr without the command line")
    assert capsys.readouterr().err == ""
