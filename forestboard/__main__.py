import sys

from forestboard.cli import main

sys.exit(main())
