import sys

from smcspo.cli import main

sys.exit(main())
