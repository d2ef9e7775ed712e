"""Running the ``blade-cam`` CLI in process, for the tests of inputs blade_cam never made."""

from __future__ import annotations

from blade_cam.cli.main import main


def cli_errors(argv, capsys) -> tuple[int, list[str]]:
    """Exit code and the ``blade-cam: error:`` lines of an in-process run.

    argparse's exits are caught; a traceback on stderr fails the test (every refusal must
    be one line).
    """
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    lines = capsys.readouterr().err.strip().splitlines()
    assert not any("Traceback" in ln for ln in lines)
    return code, [ln for ln in lines if ln.startswith("blade-cam: error:")]
