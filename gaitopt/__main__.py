"""``python -m gaitopt`` and the ``gaitopt`` command: the command line
(:mod:`gaitopt.app.cli`), with a Ctrl-C while it starts (importing NumPy and CasADi takes
a moment) ending as "interrupted", exit 130, like one during the work."""
import sys


def run() -> int:
    try:
        from gaitopt.app.cli import main
    except KeyboardInterrupt:
        print("gaitopt: interrupted", file=sys.stderr)
        return 130
    return main()


if __name__ == "__main__":
    sys.exit(run())
