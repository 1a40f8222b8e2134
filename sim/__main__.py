from .cli import main
from .errors import process_exit_code

raise SystemExit(process_exit_code(main()))
