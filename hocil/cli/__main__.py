"""``python -m hocil.cli ...``: the ``hocil`` command without the console script."""

from hocil.cli import console_main

console_main()
