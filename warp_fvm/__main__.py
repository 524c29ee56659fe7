import sys

from . import interrupts

interrupts.early()  # before the imports of the command line: a signal is counted, not fatal

from .cli import main  # noqa: E402

sys.exit(main())
