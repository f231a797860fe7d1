"""What tests/test_capture_hardening*.py share: hypothesis settings and the check that the CLI
refuses a capture input in one error line."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

from lfsynth.cli.main import main

PROPERTY = settings(
    max_examples=50,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def one_line_error(argv, capsys, named: str, problem: str) -> str:
    """Run the CLI; assert exit 2 and one ``lfsynth: error:`` line naming ``named`` and
    ``problem``."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and err[0].startswith("lfsynth: error:")
        and named in err[0]
        and problem in err[0]
    ), err
    return err[0]
