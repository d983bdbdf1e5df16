"""``python -m robotd`` is the ``robotd`` command (and :func:`entry` its console script)."""

import sys


def entry() -> int:
    """Run the command line; a Ctrl-C while its modules load exits 130, as it does later."""
    try:
        from robotd.cli import main
    except KeyboardInterrupt:
        return 130
    return main()


if __name__ == "__main__":
    sys.exit(entry())
