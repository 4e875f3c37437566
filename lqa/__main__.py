import sys

try:
    from lqa.cli import main
except KeyboardInterrupt:  # Ctrl-C while Python imports the command: no traceback
    sys.stderr.write("interrupted\n")
    raise SystemExit(130) from None

raise SystemExit(main())
