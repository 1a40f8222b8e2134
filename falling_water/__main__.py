from sim.errors import process_exit_code

from .cli import main

raise SystemExit(process_exit_code(main()))
